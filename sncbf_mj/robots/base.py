"""The one protocol every ego robot sits behind.

A robot knows its MJCF asset, its action bounds (with units), how to read its state
from MjData (named indices), how to write an action into `data.ctrl`, its goal
distance and its stop action. Controllers and trainers see only this protocol and the
learned dynamics model, never analytic equations of motion.

State vectors always start with planar pose: `state[X], state[Y], state[YAW]`.
"""
from __future__ import annotations

import abc
from typing import ClassVar

import mujoco
import numpy as np

from sncbf_mj.sim.scene import ROBOT_PREFIX

X, Y, YAW = 0, 1, 2


def yaw_from_quat(quat: np.ndarray) -> float:
    """Heading [rad] of a (w, x, y, z) quaternion, about world z."""
    w, x, y, z = quat
    return float(np.arctan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z)))


def read_free_base(data: mujoco.MjData, qpos: int, qvel: int) -> np.ndarray:
    """(6,) x, y, yaw, forward and lateral velocity, yaw rate of a free-joint base.

    Free-joint qvel holds the linear velocity in the world frame and the angular
    velocity in the body frame."""
    q = data.qpos[qpos:qpos + 7]
    v = data.qvel[qvel:qvel + 6]
    yaw = yaw_from_quat(q[3:7])
    c, s = np.cos(yaw), np.sin(yaw)
    return np.array([q[0], q[1], yaw, c * v[0] + s * v[1], -s * v[0] + c * v[1], v[5]])


def free_base_tilt(data: mujoco.MjData, qpos: int) -> float:
    """[rad] angle between a free-joint base's z axis and the world's z axis."""
    w, x, y, z = data.qpos[qpos + 3:qpos + 7]
    n = w * w + x * x + y * y + z * z
    cos_tilt = 1.0 - 2.0 * (x * x + y * y) / n  # R[2, 2] of the (normalised) quaternion
    return float(np.arccos(np.clip(cos_tilt, -1.0, 1.0)))


def set_free_base_pose(data: mujoco.MjData, qpos: int, x: float, y: float, z: float,
                       yaw: float) -> None:
    """Put a free-joint base upright at (x, y, z) with heading `yaw`, everything at rest."""
    data.qpos[qpos:qpos + 3] = (x, y, z)
    data.qpos[qpos + 3:qpos + 7] = (np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2))
    data.qvel[:] = 0.0
    data.ctrl[:] = 0.0
    data.act[:] = 0.0


class Robot(abc.ABC):
    """Base class of an ego robot. Call `bind(model)` once per compiled scene."""

    name: ClassVar[str]
    asset: ClassVar[str]
    """MJCF file in assets/."""
    action_names: ClassVar[tuple[str, ...]]
    action_units: ClassVar[tuple[str, ...]]
    action_low: ClassVar[np.ndarray]
    action_high: ClassVar[np.ndarray]
    state_names: ClassVar[tuple[str, ...]]
    radius: ClassVar[float]
    """[m] radius of the disc that bounds the robot's footprint."""
    heading_control: ClassVar[bool]
    """True when the robot has a heading it steers (car, Dubins); False for point
    robots, whose state[YAW] is always 0 and whose actions are world-frame vectors."""
    commands_acceleration: ClassVar[bool] = False
    """True when the action sets an acceleration (the double integrator): one period's
    displacement then hardly depends on the action."""
    free_base: ClassVar[bool] = False
    """True when the root is a free joint at qpos address `_qpos` (it can tip over)."""

    # -- binding -------------------------------------------------------------------
    def bind(self, model: mujoco.MjModel) -> None:
        """Resolve names to indices in a compiled scene."""
        self._bind(model)

    @abc.abstractmethod
    def _bind(self, model: mujoco.MjModel) -> None: ...

    def _joint(self, model: mujoco.MjModel, name: str):
        return model.joint(ROBOT_PREFIX + name)

    def _actuator_id(self, model: mujoco.MjModel, name: str) -> int:
        return model.actuator(ROBOT_PREFIX + name).id

    # -- sizes ---------------------------------------------------------------------
    @property
    def action_dim(self) -> int:
        return len(self.action_names)

    @property
    def state_dim(self) -> int:
        return len(self.state_names)

    # -- actions -------------------------------------------------------------------
    def check_action(self, action) -> np.ndarray:
        """Return `action` as a float64 (action_dim,) array, or raise ValueError.

        Nothing is clipped: an out-of-bounds action is an error, since silently
        clipping it would hide a controller bug.
        """
        raw = np.asarray(action)
        if raw.dtype.kind not in "iuf":
            raise TypeError(f"{self.name}: action must be real numbers (int or float) for "
                            f"{self.action_names}, got {raw.dtype} values {action!r}")
        a = raw.astype(np.float64)
        if a.shape != (self.action_dim,):
            raise ValueError(
                f"{self.name}: action must have shape ({self.action_dim},) "
                f"for {self.action_names}, got shape {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{self.name}: action contains NaN or inf: {a}")
        tol = 1e-9
        if np.any(a < self.action_low - tol) or np.any(a > self.action_high + tol):
            bounds = ", ".join(f"{n} in [{lo:g}, {hi:g}] {u}" for n, lo, hi, u in zip(
                self.action_names, self.action_low, self.action_high, self.action_units))
            raise ValueError(f"{self.name}: action {a} is out of bounds ({bounds}); "
                             "clip it in the controller if that is what you want")
        return a

    @abc.abstractmethod
    def apply_action(self, data: mujoco.MjData, action: np.ndarray) -> None:
        """Write a checked action into `data.ctrl`."""

    @abc.abstractmethod
    def stop_action(self, state: np.ndarray) -> np.ndarray:
        """The action that brings the robot to rest from `state`."""

    # -- state ---------------------------------------------------------------------
    @abc.abstractmethod
    def read_state(self, data: mujoco.MjData) -> np.ndarray:
        """(state_dim,) state read from MjData; named by `state_names`."""

    @abc.abstractmethod
    def set_pose(self, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        """Place the robot at rest at a planar pose (call mj_forward afterwards)."""

    def position(self, state: np.ndarray) -> np.ndarray:
        """(..., 2) planar position [m] from (..., state_dim) states."""
        return np.asarray(state)[..., X:Y + 1]

    def goal_distance(self, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
        """(...,) planar distance [m] from the robot to `goal` (2,)."""
        return np.linalg.norm(self.position(state) - np.asarray(goal)[:2], axis=-1)

    def tilt(self, data: mujoco.MjData) -> float:
        """[rad] how far the robot's up axis leans from vertical (0 for robots on planar
        slides, which cannot tip)."""
        return free_base_tilt(data, self._qpos) if self.free_base else 0.0

    def world_velocity(self, data: mujoco.MjData) -> np.ndarray:
        """(2,) planar velocity [m/s] of the robot's root body in the world frame."""
        return self._root_qvel(data)[:2].copy()

    @abc.abstractmethod
    def _root_qvel(self, data: mujoco.MjData) -> np.ndarray: ...
