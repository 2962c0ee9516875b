"""Named arenas: where the robot's route lies and how the crowd walks, one registry.

    env = get_arena("crossing").make_env("car", 60)          # any arena: a scenario
    nav = get_arena("crossing").nav_config("car", n_pedestrians=60)
    register_arena("my_arena", MyArena(...))                  # anything with make_env

An arena is anything with `make_env(robot, n_pedestrians, pedestrians_see_robot=False,
**overrides)` returning a scenario. `Arena` below is a square NavigationEnv arena;
"crowdnav" (scenarios.crowdnav.CrowdNavArena) is CrowdNav's circle-crossing scene.

"room" is the hardware twin's 8 m room with uniform pedestrian goals. "crossing" is the
density study's arena (paper Fig. 5), one arena for every density from 6 to 600
pedestrians (`DENSITIES`):

- a 27 m square (half side 13.5 m), so that 600 pedestrians of radius 0.3 m cover 23%
  of it (at most 25%, and well below the 45% that `movers.spawn` can place without
  overlap);
- the robot's start and goal lie in the central 10 m square, at least 6 m apart, so
  every route is 6-14 m long and far from the edges, and the crowd around it is the
  arena's density;
- pedestrians shuttle across the robot's route line ("crossing" goals: reflected across
  the line), so even 6 blind pedestrians cross the route: the goal-seeking nominal car
  collides in 21 of 60 episodes there (docs/density.md), while 600 spread over the whole
  square rather than jamming at one point as circle crossing would.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.robots import make_robot
from sncbf_mj.scenarios.crowdnav import CROWDNAV, CrowdNavArena
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

DENSITIES = (6, 12, 30, 60, 120, 360, 600)
"""Pedestrian counts of the density study: 1x to 100x the training count of 6."""


@dataclass(frozen=True)
class Arena:
    half_size: float
    """[m] half the side of the square arena."""
    route_half_size: float | None
    """[m] the robot's start and goal lie in the central square of this half side."""
    min_goal_distance: float
    """[m] smallest start-to-goal distance."""
    time_limit: float
    """[s] episode length before a timeout."""
    pedestrian_goals: str
    """CrowdConfig.goals: "uniform" or "crossing"."""
    pedestrian_radius: float = CrowdConfig.radius
    """[m] pedestrian radius."""
    pedestrian_speed_range: tuple[float, float] = CrowdConfig.speed_range
    """[m/s] range of the pedestrians' preferred speeds."""
    test_pedestrians: int = 60
    """Pedestrians in the deployed test of a barrier trained here, unless the training
    names its own (BarrierTrainingConfig.test_pedestrians)."""

    def nav_config(self, robot: str, n_pedestrians: int, pedestrians_see_robot: bool = False,
                   crowd: dict | None = None, **overrides) -> NavConfig:
        """The NavConfig of this arena; `crowd` replaces CrowdConfig fields by name (e.g.
        {"radius": 0.2, "speed_range": (0.5, 1.0)}), `overrides` NavConfig fields."""
        fields_crowd = dict(radius=self.pedestrian_radius, goals=self.pedestrian_goals,
                            speed_range=self.pedestrian_speed_range,
                            sees_robot=pedestrians_see_robot,
                            robot_radius=make_robot(robot).radius)
        unknown = set(crowd or {}) - {f.name for f in dataclasses.fields(CrowdConfig)}
        if unknown:
            raise ValueError(f"Arena.nav_config: crowd settings {sorted(unknown)} are not "
                             "CrowdConfig fields")
        crowd = CrowdConfig(**{**fields_crowd, **(crowd or {})})
        fields = dict(robot=robot, n_pedestrians=n_pedestrians, arena_half_size=self.half_size,
                      route_half_size=self.route_half_size,
                      min_goal_distance=self.min_goal_distance, time_limit=self.time_limit,
                      crowd=crowd)
        unknown = set(overrides) - {f.name for f in dataclasses.fields(NavConfig)}
        if unknown:
            raise ValueError(f"Arena.nav_config: {sorted(unknown)} are not NavConfig fields")
        return NavConfig(**{**fields, **overrides})

    def make_env(self, robot: str, n_pedestrians: int, pedestrians_see_robot: bool = False,
                 crowd: dict | None = None, **overrides) -> NavigationEnv:
        """The arena's scenario; `crowd` replaces CrowdConfig fields, `overrides`
        NavConfig fields, by name."""
        return NavigationEnv(self.nav_config(robot, n_pedestrians, pedestrians_see_robot,
                                             crowd, **overrides))


ARENAS: dict = {
    "room": Arena(half_size=4.0, route_half_size=None, min_goal_distance=4.0, time_limit=20.0,
                  pedestrian_goals="uniform"),
    "crossing": Arena(half_size=13.5, route_half_size=5.0, min_goal_distance=6.0,
                      time_limit=25.0, pedestrian_goals="crossing"),
}


ARENAS[CROWDNAV] = CrowdNavArena()


def register_arena(name: str, arena) -> None:
    """Add an arena under `name` (it must have make_env); refuses a name in use."""
    if name in ARENAS:
        raise ValueError(f"arena {name!r} is registered already; choose another name")
    if not callable(getattr(arena, "make_env", None)):
        raise TypeError(f"arena {name!r} has no make_env(robot, n_pedestrians, ...) method")
    ARENAS[name] = arena


def get_arena(name: str):
    if name not in ARENAS:
        raise ValueError(f"unknown arena {name!r}; choose one of {sorted(ARENAS)}")
    return ARENAS[name]
