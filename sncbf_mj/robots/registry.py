"""A plain registry of ego robots by name."""
from __future__ import annotations

from sncbf_mj.robots.base import Robot
from sncbf_mj.robots.car import Car

ROBOTS: dict[str, type[Robot]] = {
    "car": Car,
}


def make_robot(name: str) -> Robot:
    """A new, unbound robot; raises ValueError listing the known names."""
    try:
        return ROBOTS[name]()
    except KeyError:
        raise ValueError(f"unknown robot {name!r}; choose one of {sorted(ROBOTS)}") from None
