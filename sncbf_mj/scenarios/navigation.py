"""Navigation among ORCA pedestrians: the robot drives to a goal through a crowd.

`reset(seed)` draws a start, a heading, a goal at least `min_goal_distance` away and a
non-overlapping crowd; `step(action)` advances one control period (`control_dt`, a
whole number of physics steps). A collision is a MuJoCo contact between a robot geom
and a pedestrian geom at any substep. Observations, step information and snapshots
follow the scenario contract of `sncbf_mj.scenarios.base`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.movers.orca import CrowdConfig, OrcaCrowd
from sncbf_mj.movers.spawn import sample_separated
from sncbf_mj.robots import make_robot
from sncbf_mj.scenarios.base import MujocoScenario, Observation, StepInfo, WorldState, to_robot_frame
from sncbf_mj.sim.physics import Physics
from sncbf_mj.sim.scene import SceneSpec, build_scene


@dataclass(frozen=True)
class NavConfig:
    """A navigation scenario."""

    robot: str = "car"
    """Ego robot name (see sncbf_mj.robots.ROBOTS)."""
    n_pedestrians: int = 6
    arena_half_size: float = 5.0
    """[m] the arena is a square of side 2 * arena_half_size."""
    control_dt: float = 0.1
    """[s] control period; a whole number of physics steps."""
    timestep: float = 0.005
    """[s] physics timestep."""
    history_len: int = 8
    """k: number of past relative states per pedestrian in the observation."""
    time_limit: float = 30.0
    """[s] episode length before a timeout."""
    goal_tolerance: float = 0.3
    """[m] goal reached when the robot's root is this close."""
    min_goal_distance: float = 4.0
    """[m] smallest start-to-goal distance drawn at reset."""
    route_half_size: float | None = None
    """[m] the robot's start and goal are drawn in the central square of this half side
    (None: the whole arena, less the robot's margin); the crowd fills the whole arena."""
    spawn_clearance: float = 1.0
    """[m] free gap between pedestrians and the robot's start and goal at reset."""
    crowd: CrowdConfig = field(default_factory=CrowdConfig)
    cull_contacts: bool = True
    """Skip collision checks for pedestrians that cannot reach the robot this period."""
    walls: bool = False
    """Walls on the arena's edge (an indoor room): a wall contact is a collision, the
    pedestrians avoid the walls (ORCA obstacles), and the observation appends each wall
    as a static obstacle (MujocoScenario.wall_points)."""
    flip_tilt: float = 1.0
    """[rad] a robot whose up axis leans further than this from vertical (about 57 deg)
    has tipped over: StepInfo.upright turns False and the episode ends."""

    def __post_init__(self):
        check_int("NavConfig.n_pedestrians", self.n_pedestrians, low=0)
        check_int("NavConfig.history_len", self.history_len, low=1)
        check_real("NavConfig.arena_half_size", self.arena_half_size, low=0.5,
                   fix="the arena is a square of side 2 * arena_half_size metres")
        check_real("NavConfig.control_dt", self.control_dt, low=0.0, low_open=True)
        check_real("NavConfig.timestep", self.timestep, low=0.0, low_open=True)
        check_real("NavConfig.time_limit", self.time_limit, low=0.0, low_open=True)
        check_real("NavConfig.goal_tolerance", self.goal_tolerance, low=0.0, low_open=True)
        check_real("NavConfig.min_goal_distance", self.min_goal_distance, low=0.0)
        check_real("NavConfig.spawn_clearance", self.spawn_clearance, low=0.0)
        check_real("NavConfig.flip_tilt", self.flip_tilt, low=0.0, high=np.pi, low_open=True)
        if self.route_half_size is not None:
            check_real("NavConfig.route_half_size", self.route_half_size, low=0.0,
                       high=self.arena_half_size, low_open=True,
                       fix="the route box must lie inside the arena")
        if self.min_goal_distance >= 2 * self.arena_half_size * 1.2:
            raise ValueError(f"NavConfig.min_goal_distance={self.min_goal_distance} m does not "
                             f"fit in an arena of half size {self.arena_half_size} m; lower it "
                             "or enlarge arena_half_size")


class NavigationEnv(MujocoScenario):
    """The robot drives to a goal through a crowd. See the module docstring."""

    def __init__(self, config: NavConfig = NavConfig()):
        self.config = config
        self.robot = make_robot(config.robot)
        self.scene = SceneSpec(self.robot.asset, config.n_pedestrians,
                               config.crowd.radius, config.arena_half_size, config.timestep,
                               config.walls)
        model = build_scene(self.scene)
        self.robot.bind(model)
        physics = Physics(model, config.n_pedestrians, config.control_dt,
                               self.robot.radius, config.cull_contacts)
        self.crowd = OrcaCrowd(config.n_pedestrians, config.arena_half_size,
                               config.control_dt, config.crowd, walls=config.walls)
        self._setup(self.robot, physics, self.crowd, config.history_len, config.time_limit,
                    config.flip_tilt, config.arena_half_size if config.walls else None)
        self._resetting = False

    # -- episode -------------------------------------------------------------------
    def reset(self, seed: int | None = None, rng: np.random.Generator | None = None) -> Observation:
        """Start an episode. Give either `seed` or an `rng`; the same seed gives the same episode."""
        rng = self._episode_rng(seed, rng)
        self._rng = rng
        cfg = self.config
        margin = self.robot.radius + 0.2
        half = cfg.arena_half_size - margin
        if cfg.route_half_size is not None:
            half = min(half, cfg.route_half_size)
        for _ in range(1000):
            start, goal = rng.uniform(-half, half, size=(2, 2))
            if np.linalg.norm(goal - start) >= cfg.min_goal_distance:
                break
        else:
            raise ValueError("could not draw a start and goal min_goal_distance apart")
        yaw = rng.uniform(-np.pi, np.pi)
        ped_xy = sample_separated(
            rng, cfg.n_pedestrians, cfg.arena_half_size - cfg.crowd.radius,
            2.0 * cfg.crowd.radius, avoid=np.stack([start, goal]),
            avoid_sep=cfg.crowd.radius + self.robot.radius + cfg.spawn_clearance)
        return self.reset_to(start, yaw, goal, ped_xy, rng)

    def reset_to(self, start, yaw, goal, obstacle_xy, rng) -> Observation:
        """As MujocoScenario.reset_to; the crowd's route (for "crossing" goals) is start -> goal."""
        self.crowd.route = np.array([start, goal], dtype=float).reshape(2, 2)
        self._resetting = True
        try:
            return super().reset_to(start, yaw, goal, obstacle_xy, rng)
        finally:
            self._resetting = False

    def _goal_reached(self, state: np.ndarray) -> bool:
        return bool(self.robot.goal_distance(state, self.goal) < self.config.goal_tolerance)

    def obstacle_radius(self) -> float:
        return self.config.crowd.radius

    def draw_goal(self, rng: np.random.Generator, margin: float) -> np.ndarray:
        """A new goal uniform in the arena, `margin` [m] inside its edge, or in the route
        box (NavConfig.route_half_size) where there is one (set it with set_goal)."""
        half = self.config.arena_half_size - margin
        if self.config.route_half_size is not None:
            half = min(half, self.config.route_half_size)
        return rng.uniform(-half, half, 2)

    def set_goal(self, goal) -> None:
        """As MujocoScenario.set_goal; mid-episode, the crowd's route becomes the robot's
        position -> the new goal (pedestrians' next "crossing" goals cross it)."""
        super().set_goal(goal)
        if not self._resetting:
            xy = self.robot.position(self.robot.read_state(self.data))
            self.crowd.route = np.array([xy, self.goal], dtype=float)


__all__ = ["NavConfig", "NavigationEnv", "Observation", "StepInfo", "WorldState", "to_robot_frame"]
