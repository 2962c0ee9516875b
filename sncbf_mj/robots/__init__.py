"""Ego robots, found by name through `make_robot`."""
from sncbf_mj.robots.base import Robot
from sncbf_mj.robots.registry import NAVIGATION_ROBOTS, PAPER_ROBOTS, ROBOTS, make_robot

__all__ = ["Robot", "NAVIGATION_ROBOTS", "PAPER_ROBOTS", "ROBOTS", "make_robot"]
