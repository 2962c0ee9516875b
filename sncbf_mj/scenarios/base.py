"""The scenario contract, and the MuJoCo base every scenario builds on.

A scenario is an episode in a MuJoCo world: an ego robot, N kinematic obstacles moved
by an `ObstacleMover`, and a target (a goal point). Every scenario offers

    reset(seed)              -> Observation
    step(action)             -> (Observation, StepInfo)
    get_world_state()        -> WorldState      (a full snapshot)
    set_world_state(state)                      (repeating an action repeats the step)

`MujocoScenario` implements all of it on top of `sim.physics.Physics` (substeps, the
contact scan, contact culling, MuJoCo save/restore); a concrete scenario adds how an
episode is drawn (`reset`) and when the target counts as reached.

Observation:
    ego              (state_dim,)  robot state, named by `robot.state_names`
    goal             (2,)          target position [m], world frame
    obstacles_world  (N, k, 4)     last k states of each obstacle, oldest first:
                                   position [m] and velocity [m/s], world frame
    obstacles        (N, k, 4)     the same in the robot's current frame (x forward,
                                   y left), positions relative to the robot's root
"""
from __future__ import annotations

import abc
import functools
import dataclasses
from dataclasses import dataclass
from typing import Any, Protocol

import mujoco
import numpy as np

from sncbf_mj.movers.base import ObstacleMover
from sncbf_mj.robots.base import Robot
from sncbf_mj.sim.physics import Contact, Physics


@dataclass
class Observation:
    ego: np.ndarray
    goal: np.ndarray
    obstacles_world: np.ndarray

    @functools.cached_property
    def obstacles(self) -> np.ndarray:
        """(N, k, 4) robot-frame history, computed on first access."""
        return to_robot_frame(self.obstacles_world, self.ego)


@dataclass
class StepInfo:
    collision: bool
    """Any robot-obstacle contact during this control period."""
    contacts: list[Contact]
    """Every contact found, with obstacle index, time and contact depth."""
    colliders: tuple[int, ...]
    """Indices of obstacles touched during this period."""
    goal_reached: bool
    """The robot reached the target (success, unless it also collided)."""
    min_distance: float
    """[m] smallest distance from the robot's root to an obstacle's surface (centre
    distance minus the obstacle radius; inf with no obstacles): a cheap proxy."""
    clearance: float
    """[m] the geometric separation between the robot's collision geoms and the nearest
    obstacle (negative: penetration), capped at sim.physics.CLEARANCE_CAP."""
    time: float
    """[s] simulation time at the end of the period."""
    timeout: bool
    tilt: float = 0.0
    """[rad] angle between the robot's up axis and the vertical at the end of the period."""
    upright: bool = True
    """False when tilt exceeds the scenario's flip_tilt: the robot has tipped over, and
    the episode ends (its own outcome, 'flipped')."""
    off_road: bool = False
    """The robot left the drivable area (the highway's road; the crowd arenas have none):
    the episode ends (its own outcome, 'off_road')."""


@dataclass
class WorldState:
    """A full snapshot: MuJoCo state, mover state and scenario state."""

    physics: np.ndarray
    movers: Any
    history: np.ndarray
    goal: np.ndarray
    time: float
    step_count: int
    rng_state: dict


def same_world_state(a, b) -> bool:
    """Whether two snapshots (WorldState, or any nest of dataclasses, arrays, dicts,
    sequences and scalars) are equal bit for bit."""
    if type(a) is not type(b):
        return False
    if isinstance(a, np.ndarray):
        return a.shape == b.shape and a.dtype == b.dtype and bool(np.array_equal(a, b))
    if dataclasses.is_dataclass(a):
        return all(same_world_state(getattr(a, f.name), getattr(b, f.name))
                   for f in dataclasses.fields(a))
    if isinstance(a, dict):
        return a.keys() == b.keys() and all(same_world_state(a[k], b[k]) for k in a)
    if isinstance(a, (list, tuple)):
        return len(a) == len(b) and all(same_world_state(x, y) for x, y in zip(a, b))
    return a == b


class Scenario(Protocol):
    robot: Robot

    def reset(self, seed: int | None = None, rng: np.random.Generator | None = None) -> Observation: ...
    def step(self, action) -> tuple[Observation, StepInfo]: ...
    def get_world_state(self) -> WorldState: ...
    def set_world_state(self, state: WorldState) -> None: ...


class MujocoScenario(abc.ABC):
    """Physics + mover + obstacle history + target, stepped a control period at a time.

    Subclasses call `_setup` in __init__ and implement `reset` (drawing an episode, then
    `reset_to`), `_goal_reached` and `obstacle_radius`. `action_kind` says what `step`
    takes: "continuous" (the robot's action box) or "meta" (meta-action indices, the
    highway's); controllers are registered for one of the two."""

    action_kind = "continuous"

    def _setup(self, robot: Robot, physics: Physics, mover: ObstacleMover,
               history_len: int, time_limit: float, flip_tilt: float,
               walls_half: float | None = None) -> None:
        """walls_half: the inner faces of four walls at +-walls_half [m], or None."""
        self.robot, self.physics, self.mover = robot, physics, mover
        self.time_limit, self.flip_tilt = time_limit, flip_tilt
        self.walls_half = walls_half
        n = physics.n_pedestrians
        self._history = np.zeros((history_len, n, 4))  # world frame, oldest first
        self.goal = np.zeros(2)
        self.time = 0.0
        self._rng: np.random.Generator | None = None

    @property
    def model(self) -> mujoco.MjModel:
        return self.physics.model

    @property
    def data(self) -> mujoco.MjData:
        return self.physics.data

    @property
    def n_movers(self) -> int:
        """Moving obstacles (the mover's), the first n_movers obstacle indices."""
        return self.physics.n_pedestrians

    @property
    def n_obstacles(self) -> int:
        """Moving obstacles, then static walls (4 when the scene has them)."""
        return self.physics.n_pedestrians + len(self.physics.index.wall_geoms)

    @property
    def history_len(self) -> int:
        """k: past states per obstacle in the observation."""
        return self._history.shape[0]

    # -- episode -------------------------------------------------------------------
    @abc.abstractmethod
    def reset(self, seed: int | None = None, rng: np.random.Generator | None = None) -> Observation:
        """Draw an episode from `seed` or `rng` and start it (the same seed, the same episode)."""

    @staticmethod
    def _episode_rng(seed: int | None, rng: np.random.Generator | None) -> np.random.Generator:
        return episode_generator(seed, rng)

    def reset_to(self, start: np.ndarray, yaw: float, goal: np.ndarray,
                 obstacle_xy: np.ndarray, rng: np.random.Generator) -> Observation:
        """Start an episode from given poses (used by reset, tests and scripted scenes)."""
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.physics.uncull()
        self._rng = rng
        self.set_goal(goal)
        self.robot.set_pose(d, float(start[0]), float(start[1]), float(yaw))
        xy = np.asarray(obstacle_xy, dtype=float).reshape(self.n_movers, 2)
        self.physics.set_pedestrian_xy(xy)
        mujoco.mj_forward(m, d)
        self.mover.reset(rng, xy)
        self.time = 0.0
        self.physics.step_count = 0
        self._history[:] = np.concatenate([xy, np.zeros_like(xy)], axis=1)[None]
        return self.observation()

    def set_goal(self, goal) -> None:
        """Move the target to `goal` (2,) [m], e.g. a new goal after reaching one."""
        g = np.asarray(goal, dtype=float)
        if g.shape != (2,) or not np.all(np.isfinite(g)):
            raise ValueError(f"goal must be a finite (2,) position [m], got {goal!r}")
        self.goal = g.copy()

    def step(self, action) -> tuple[Observation, StepInfo]:
        """Advance one control period with `action` (checked, never clipped)."""
        if self._rng is None:
            raise RuntimeError("call reset(seed) before step()")
        a = self.robot.check_action(action)
        d = self.data
        robot_xy = self.robot.position(self.robot.read_state(d)).copy()
        robot_vel = self.robot.world_velocity(d)
        velocity = self.mover.step(robot_xy, robot_vel)
        self.robot.apply_action(d, a)
        contacts = self.physics.step(velocity, robot_xy, float(np.hypot(*robot_vel)))
        xy = self.physics.pedestrian_xy()
        self.mover.position[:] = xy  # the physics is the truth
        self.time = float(d.time)
        self._history[:-1] = self._history[1:]
        self._history[-1, :, :2] = xy
        self._history[-1, :, 2:] = velocity
        state = self.robot.read_state(d)
        if not np.all(np.isfinite(state)):
            raise FloatingPointError(f"physics produced a non-finite robot state {state}")
        tilt = self.robot.tilt(d)
        info = StepInfo(
            collision=bool(contacts), contacts=contacts,
            colliders=tuple(sorted({c.pedestrian for c in contacts})),
            goal_reached=self._goal_reached(state), min_distance=self.min_distance(state, xy),
            clearance=self.physics.clearance(self.robot.position(state)),
            time=self.time, timeout=self.time >= self.time_limit - 1e-9,
            tilt=tilt, upright=tilt <= self.flip_tilt)
        return self.observation(state), info

    @abc.abstractmethod
    def _goal_reached(self, state: np.ndarray) -> bool:
        """Whether the robot at `state` has reached the target."""

    @abc.abstractmethod
    def obstacle_radius(self) -> float:
        """[m] radius of the obstacles' discs."""

    # -- observation ---------------------------------------------------------------
    def observation(self, state: np.ndarray | None = None) -> Observation:
        state = self.robot.read_state(self.data) if state is None else state
        world = self._history.transpose(1, 0, 2)  # (N, k, 4)
        if self.walls_half is not None:
            points = self.wall_points(self.robot.position(state))
            static = np.concatenate([points, np.zeros_like(points)], axis=1)  # at rest
            world = np.concatenate([world, np.repeat(static[:, None], self.history_len, 1)])
        return Observation(state, self.goal.copy(), np.ascontiguousarray(world))

    def wall_points(self, robot_xy: np.ndarray) -> np.ndarray:
        """(4, 2) each wall as a static obstacle disc: the wall point nearest the robot,
        moved outward by the obstacle radius, so that the distance to the disc is the
        distance to the wall (east, west, north, south)."""
        h, r = self.walls_half, self.obstacle_radius()
        x, y = np.clip(robot_xy, -h, h)
        return np.array([[h + r, y], [-h - r, y], [x, h + r], [x, -h - r]])

    def min_distance(self, state: np.ndarray, obstacle_xy: np.ndarray | None = None) -> float:
        if self.n_obstacles == 0:
            return float("inf")
        xy = self.physics.pedestrian_xy() if obstacle_xy is None else obstacle_xy
        if self.walls_half is not None:
            xy = np.concatenate([xy, self.wall_points(self.robot.position(state))])
        diff = xy - self.robot.position(state)
        return float(np.sqrt(np.min(np.einsum("ij,ij->i", diff, diff))) - self.obstacle_radius())

    def touching(self, obstacle: int) -> bool:
        """Whether the robot touches `obstacle` in the current (e.g. just restored) state."""
        return self.physics.touching(obstacle)

    # -- save / restore ------------------------------------------------------------
    def get_world_state(self) -> WorldState:
        return WorldState(self.physics.get_state(), self.mover.get_state(),
                          self._history.copy(), self.goal.copy(), self.time,
                          self.physics.step_count, dict(self._rng.bit_generator.state))

    def set_world_state(self, s: WorldState) -> None:
        """Restore a snapshot; repeating an action then repeats the next state exactly."""
        self.physics.set_state(s.physics)
        self.mover.set_state(s.movers)
        self._history[:] = s.history
        self.goal = s.goal.copy()
        self.time = s.time
        self.physics.step_count = s.step_count
        self._rng.bit_generator.state = dict(s.rng_state)


def episode_generator(seed: int | None, rng: np.random.Generator | None) -> np.random.Generator:
    """The generator an episode draws from: `rng` when given, else one seeded with `seed`."""
    if rng is not None:
        return rng
    if seed is None:
        raise ValueError("reset needs a seed (int) or an np.random.Generator")
    return np.random.default_rng(seed)


def to_robot_frame(world: np.ndarray, state: np.ndarray) -> np.ndarray:
    """(..., 4) world-frame (x, y, vx, vy) -> robot frame of `state` (pose in state[:3])."""
    c, s = np.cos(state[2]), np.sin(state[2])
    rot = np.array([[c, s], [-s, c]])  # world -> robot
    out = np.empty_like(world)
    out[..., :2] = (world[..., :2] - state[:2]) @ rot.T
    out[..., 2:] = world[..., 2:] @ rot.T
    return out
