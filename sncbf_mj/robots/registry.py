"""A plain registry of ego robots by name."""
from __future__ import annotations

from sncbf_mj.robots.base import Robot
from sncbf_mj.robots.car import Car
from sncbf_mj.robots.dubins import Dubins, Unicycle
from sncbf_mj.robots.highway_car import HighwayCar
from sncbf_mj.robots.point import DoubleIntegrator, Holonomic, SingleIntegrator

ROBOTS: dict[str, type[Robot]] = {
    "single_integrator": SingleIntegrator,
    "double_integrator": DoubleIntegrator,
    "dubins": Dubins,
    "car": Car,
    "holonomic": Holonomic,
    "unicycle": Unicycle,
    "highway_car": HighwayCar,
}
PAPER_ROBOTS = ("single_integrator", "double_integrator", "dubins", "car")
"""The paper's four ego robots (the density study's); "holonomic" and "unicycle" are
CrowdNav's (its benchmark's robots, radius 0.3 m, at most 1 m/s)."""
NAVIGATION_ROBOTS = tuple(n for n in ROBOTS if n != "highway_car")
"""Robots of the crowd scenes; "highway_car" (4.7 m, up to 40 m/s) drives the highway
scenario (scenarios.highway) only."""


def make_robot(name: str) -> Robot:
    """A new, unbound robot; raises ValueError listing the known names."""
    try:
        return ROBOTS[name]()
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; choose one of {sorted(ROBOTS)}") from None
