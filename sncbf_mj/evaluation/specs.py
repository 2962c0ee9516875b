"""The three specs of an evaluation: which scenario, which controllers, which protocol.

Parameters that belong to a checkpoint (history length, the barrier's γ and sensing
radius) are read from it, never restated here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import torch

from sncbf_mj.common.validation import check_real
from sncbf_mj.controllers import make_controller
from sncbf_mj.controllers.base import Controller, controller_settings, unknown_settings
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.models.ensemble import load_barrier
from sncbf_mj.robots import make_robot
from sncbf_mj.scenarios.arenas import get_arena
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv


@dataclass(frozen=True)
class ScenarioSpec:
    """A navigation scenario among ORCA pedestrians, in one of scenarios.arenas.ARENAS.

    arena_half_size, route_half_size, time_limit and min_goal_distance left at None take
    the arena's."""

    robot: str = "car"
    pedestrians: int = 6
    arena: str = "room"
    """A name in scenarios.arenas.ARENAS ("room": the twin's room; "crossing": the
    density study's arena)."""
    arena_half_size: float | None = None
    """[m] half the side of the square arena (None: the arena's)."""
    time_limit: float | None = None
    """[s] episode length before a timeout (None: the arena's)."""
    min_goal_distance: float | None = None
    """[m] smallest start-to-goal distance (None: the arena's)."""
    route_half_size: float | None = None
    """[m] start and goal lie in the central square of this half side (None: the arena's)."""
    pedestrians_see_robot: bool = False
    """Whether ORCA pedestrians avoid the robot."""
    walls: bool = False
    """Walls on the arena's edge (NavConfig.walls)."""
    pedestrian_radius: float | None = None
    """[m] pedestrian radius (None: the arena's)."""
    pedestrian_speed_range: tuple[float, float] | None = None
    """[m/s] range of the pedestrians' preferred speeds (None: the arena's)."""
    seen_radius_scale: float | None = None
    """With pedestrians_see_robot: pedestrians avoid the robot as a disc of this many
    times its footprint radius (CrowdConfig.robot_radius), so below 1 they give it less
    room than it needs (None: 1, its own radius)."""

    def __post_init__(self):
        get_arena(self.arena)
        if self.seen_radius_scale is not None:
            if not self.pedestrians_see_robot:
                raise ValueError("ScenarioSpec.seen_radius_scale needs pedestrians_see_robot=True: "
                                 "only pedestrians that see the robot avoid it")
            check_real("ScenarioSpec.seen_radius_scale", self.seen_radius_scale, low=0.0,
                       low_open=True)
        if self.pedestrian_speed_range is not None:
            object.__setattr__(self, "pedestrian_speed_range",
                               tuple(float(v) for v in self.pedestrian_speed_range))

    def _settings(self) -> dict:
        """The arena settings this spec replaces: NavConfig fields by name, and "crowd"
        (CrowdConfig fields) where it sets any."""
        nav = {k: v for k, v in (("arena_half_size", self.arena_half_size),
                                 ("time_limit", self.time_limit),
                                 ("min_goal_distance", self.min_goal_distance),
                                 ("route_half_size", self.route_half_size))
               if v is not None}
        if self.walls:
            nav["walls"] = True
        crowd = {k: v for k, v in (("radius", self.pedestrian_radius),
                                   ("speed_range", self.pedestrian_speed_range))
                 if v is not None}
        if self.seen_radius_scale is not None:
            crowd["robot_radius"] = make_robot(self.robot).radius * self.seen_radius_scale
        if crowd:
            nav["crowd"] = crowd
        return nav

    def nav_config(self, history_len: int = NavConfig.history_len) -> NavConfig:
        return get_arena(self.arena).nav_config(
            self.robot, self.pedestrians, self.pedestrians_see_robot,
            history_len=history_len, **self._settings())

    def make(self, history_len: int = NavConfig.history_len) -> NavigationEnv:
        """The registered arena's scenario with this spec's settings."""
        return get_arena(self.arena).make_env(self.robot, self.pedestrians,
                                              self.pedestrians_see_robot,
                                              history_len=history_len, **self._settings())


@lru_cache(maxsize=16)
def _cached_dynamics(path: str, robot: str):
    return load_dynamics(path, robot=robot)[0]


@lru_cache(maxsize=16)
def _cached_barrier(paths: str, robot: str):
    return load_barrier(paths, robot=robot)


@dataclass(frozen=True)
class ControllerSpec:
    """A registered controller and its settings (checkpoint paths are strings)."""

    name: str
    settings: dict = field(default_factory=dict)
    label: str = ""
    """Row name in tables (default: the controller's name)."""

    def __post_init__(self):
        unknown = unknown_settings(self.name, self.settings)
        if unknown:
            raise ValueError(f"controller {self.name!r} has no setting(s) {unknown}; "
                             f"it takes {controller_settings(self.name)}")

    @property
    def row_name(self) -> str:
        return self.label or self.name

    def _models(self, robot: str) -> dict:
        """The settings with checkpoint paths replaced by (per-process cached) models."""
        out = dict(self.settings)
        if isinstance(out.get("dynamics"), (str, Path)) and out["dynamics"]:
            out["dynamics"] = _cached_dynamics(str(out["dynamics"]), robot)
        if isinstance(out.get("barrier"), (str, Path)) and out["barrier"]:
            out["barrier"] = _cached_barrier(str(out["barrier"]), robot)
        return out

    def history_len(self, robot: str) -> int:
        """k of the observations this controller needs: its barrier's, else the default."""
        barrier = self._models(robot).get("barrier")
        return barrier.history_len if barrier is not None else NavConfig.history_len

    def build(self, scenario, seed: int) -> Controller:
        """A fresh controller; its sampling generator is seeded with `seed`."""
        gen = torch.Generator().manual_seed(seed)
        return make_controller(self.name, scenario, gen, **self._models(scenario.robot.name))


@dataclass(frozen=True)
class EvalProtocol:
    """Which episodes every controller meets, and where they run."""

    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    episodes_per_seed: int = 4
    workers: int = 2
    """Processes of the local pool (1: run in this process)."""
    executor: str = "local"
    """Where episodes run: "local" or "ray" (evaluation.executors.EXECUTORS)."""
    address: str = ""
    """Ray cluster address for executor "ray" (empty: a private local Ray)."""

    def __post_init__(self):
        if not self.seeds:
            raise ValueError("EvalProtocol.seeds is empty: give at least one seed")
        if self.episodes_per_seed < 1:
            raise ValueError(f"episodes_per_seed must be >= 1, got {self.episodes_per_seed}")
        if self.workers < 1:
            raise ValueError(f"workers must be >= 1, got {self.workers}")
