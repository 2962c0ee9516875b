"""Ego robots, found by name through `make_robot`."""
from sncbf_mj.robots.base import Robot
from sncbf_mj.robots.registry import PAPER_ROBOTS, ROBOTS, make_robot

__all__ = ["Robot", "PAPER_ROBOTS", "ROBOTS", "make_robot"]
