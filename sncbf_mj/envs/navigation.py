"""Navigation among ORCA pedestrians: the scenario on top of the physics wrapper.

`reset(seed)` places the robot, its goal and the crowd; `step(action)` advances one
control period (`control_dt`, a whole number of physics steps). A collision is a
MuJoCo contact between a robot geom and a pedestrian geom at any substep.

Observation (see `Observation`):
    ego                (state_dim,)  robot state, named by `robot.state_names`
    goal               (2,)          goal position [m], world frame
    pedestrians        (N, k, 4)     last k relative states of each pedestrian, oldest
                                     first: position [m] and velocity [m/s] of the
                                     pedestrian, both expressed in the robot's current
                                     frame (x forward, y left), position relative to
                                     the robot's root
    pedestrians_world  (N, k, 4)     the same history in the world frame
"""
from __future__ import annotations

import functools
from dataclasses import dataclass, field

import mujoco
import numpy as np

from sncbf_mj.crowd.orca import CrowdConfig, CrowdState, OrcaCrowd
from sncbf_mj.crowd.spawn import sample_separated
from sncbf_mj.robots import make_robot
from sncbf_mj.sim.physics import Contact, Physics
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
    spawn_clearance: float = 1.0
    """[m] free gap between pedestrians and the robot's start and goal at reset."""
    crowd: CrowdConfig = field(default_factory=CrowdConfig)
    cull_contacts: bool = True
    """Skip collision checks for pedestrians that cannot reach the robot this period."""

    def __post_init__(self):
        if self.history_len < 1:
            raise ValueError(f"history_len must be >= 1, got {self.history_len}")
        if self.min_goal_distance >= 2 * self.arena_half_size * 1.2:
            raise ValueError("min_goal_distance does not fit in the arena; lower it")


@dataclass
class Observation:
    ego: np.ndarray
    goal: np.ndarray
    pedestrians_world: np.ndarray

    @functools.cached_property
    def pedestrians(self) -> np.ndarray:
        """(N, k, 4) robot-frame history, computed on first access."""
        return to_robot_frame(self.pedestrians_world, self.ego)


@dataclass
class StepInfo:
    collision: bool
    """Any robot-pedestrian contact during this control period."""
    contacts: list[Contact]
    """Every contact found, with pedestrian index and time."""
    colliders: tuple[int, ...]
    """Indices of pedestrians touched during this period."""
    goal_reached: bool
    min_distance: float
    """[m] smallest centre distance from the robot's root to a pedestrian's axis,
    minus the pedestrian radius (inf with no pedestrians)."""
    time: float
    """[s] simulation time at the end of the period."""
    timeout: bool


@dataclass
class WorldState:
    """A full snapshot: MuJoCo state, crowd state and scenario state."""

    physics: np.ndarray
    crowd: CrowdState
    history: np.ndarray
    goal: np.ndarray
    time: float
    step_count: int
    rng_state: dict


class NavigationEnv:
    """The robot drives to a goal through a crowd. See the module docstring."""

    def __init__(self, config: NavConfig = NavConfig()):
        self.config = config
        self.robot = make_robot(config.robot)
        self.scene = SceneSpec(self.robot.asset, config.n_pedestrians,
                               config.crowd.radius, config.arena_half_size, config.timestep)
        model = build_scene(self.scene)
        self.robot.bind(model)
        self.physics = Physics(model, config.n_pedestrians, config.control_dt,
                               self.robot.radius, config.cull_contacts)
        self.crowd = OrcaCrowd(config.n_pedestrians, config.arena_half_size,
                               config.control_dt, config.crowd)
        n, k = config.n_pedestrians, config.history_len
        self._history = np.zeros((k, n, 4))  # world frame, oldest first
        self.goal = np.zeros(2)
        self.time = 0.0
        self._rng: np.random.Generator | None = None

    @property
    def model(self) -> mujoco.MjModel:
        return self.physics.model

    @property
    def data(self) -> mujoco.MjData:
        return self.physics.data

    # -- episode -------------------------------------------------------------------
    def reset(self, seed: int | None = None, rng: np.random.Generator | None = None) -> Observation:
        """Start an episode. Give either `seed` or an `rng`; the same seed gives the same episode."""
        if rng is None:
            if seed is None:
                raise ValueError("reset needs a seed (int) or an np.random.Generator")
            rng = np.random.default_rng(seed)
        self._rng = rng
        cfg = self.config
        margin = self.robot.radius + 0.2
        half = cfg.arena_half_size - margin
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

    def reset_to(self, start: np.ndarray, yaw: float, goal: np.ndarray,
                 pedestrian_xy: np.ndarray, rng: np.random.Generator) -> Observation:
        """Start an episode from given poses (used by tests and scripted scenarios)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.physics.uncull()
        self._rng = rng
        self.goal = np.asarray(goal, dtype=float).copy()
        self.robot.set_pose(d, float(start[0]), float(start[1]), float(yaw))
        ped_xy = np.asarray(pedestrian_xy, dtype=float).reshape(self.config.n_pedestrians, 2)
        self.physics.set_pedestrian_xy(ped_xy)
        mujoco.mj_forward(m, d)
        self.crowd.reset(rng, ped_xy)
        self.time = 0.0
        self.physics.step_count = 0
        self._history[:] = np.concatenate([ped_xy, np.zeros_like(ped_xy)], axis=1)[None]
        return self.observation()

    def step(self, action) -> tuple[Observation, StepInfo]:
        """Advance one control period with `action` (checked, never clipped)."""
        if self._rng is None:
            raise RuntimeError("call reset(seed) before step()")
        a = self.robot.check_action(action)
        d = self.data
        robot_xy = self.robot.position(self.robot.read_state(d)).copy()
        robot_vel = self.robot.world_velocity(d)
        velocity = self.crowd.step(robot_xy, robot_vel)
        self.robot.apply_action(d, a)
        contacts = self.physics.step(velocity, robot_xy)
        ped_xy = self.physics.pedestrian_xy()
        self.crowd.position[:] = ped_xy  # the physics is the truth
        self.time = float(d.time)
        self._history[:-1] = self._history[1:]
        self._history[-1, :, :2] = ped_xy
        self._history[-1, :, 2:] = velocity
        state = self.robot.read_state(d)
        if not np.all(np.isfinite(state)):
            raise FloatingPointError(f"physics produced a non-finite robot state {state}")
        info = StepInfo(
            collision=bool(contacts), contacts=contacts,
            colliders=tuple(sorted({c.pedestrian for c in contacts})),
            goal_reached=bool(self.robot.goal_distance(state, self.goal) < self.config.goal_tolerance),
            min_distance=self.min_distance(state, ped_xy), time=self.time,
            timeout=self.time >= self.config.time_limit - 1e-9)
        return self.observation(state), info

    # -- observation ---------------------------------------------------------------
    def observation(self, state: np.ndarray | None = None) -> Observation:
        state = self.robot.read_state(self.data) if state is None else state
        world = np.ascontiguousarray(self._history.transpose(1, 0, 2))  # (N, k, 4)
        return Observation(state, self.goal.copy(), world)

    def min_distance(self, state: np.ndarray, ped_xy: np.ndarray | None = None) -> float:
        if self.config.n_pedestrians == 0:
            return float("inf")
        ped_xy = self.physics.pedestrian_xy() if ped_xy is None else ped_xy
        diff = ped_xy - self.robot.position(state)
        return float(np.sqrt(np.min(np.einsum("ij,ij->i", diff, diff))) - self.config.crowd.radius)

    # -- save / restore ------------------------------------------------------------
    def get_world_state(self) -> WorldState:
        return WorldState(self.physics.get_state(), self.crowd.get_state(),
                          self._history.copy(), self.goal.copy(), self.time,
                          self.physics.step_count, dict(self._rng.bit_generator.state))

    def set_world_state(self, s: WorldState) -> None:
        """Restore a snapshot; repeating an action then repeats the next state exactly."""
        self.physics.set_state(s.physics)
        self.crowd.set_state(s.crowd)
        self._history[:] = s.history
        self.goal = s.goal.copy()
        self.time = s.time
        self.physics.step_count = s.step_count
        self._rng.bit_generator.state = dict(s.rng_state)


def to_robot_frame(world: np.ndarray, state: np.ndarray) -> np.ndarray:
    """(..., 4) world-frame (x, y, vx, vy) -> robot frame of `state` (pose in state[:3])."""
    c, s = np.cos(state[2]), np.sin(state[2])
    rot = np.array([[c, s], [-s, c]])  # world -> robot
    out = np.empty_like(world)
    out[..., :2] = (world[..., :2] - state[:2]) @ rot.T
    out[..., 2:] = world[..., 2:] @ rot.T
    return out
