"""Point robots on planar slide joints: single integrator and double integrator.

Both have no heading: state[YAW] is always 0 and actions are world-frame vectors.
    SingleIntegrator  action (vx, vy) [m/s] in [-1.5, 1.5]^2 (velocity servos)
    DoubleIntegrator  action (ax, ay) [m/s^2] in [-2, 2]^2 (forces on a 1 kg body)
    state (5,): x, y [m], yaw (= 0) [rad], vx, vy [m/s]
"""
from __future__ import annotations

import mujoco
import numpy as np

from sncbf_mj.robots.base import Robot


class _PointRobot(Robot):
    state_names = ("x", "y", "yaw", "vx", "vy")
    radius = 0.25
    heading_control = False

    def _bind(self, model: mujoco.MjModel) -> None:
        jx, jy = self._joint(model, "slide_x"), self._joint(model, "slide_y")
        self._qpos = np.array([model.jnt_qposadr[jx.id], model.jnt_qposadr[jy.id]])
        self._qvel = np.array([model.jnt_dofadr[jx.id], model.jnt_dofadr[jy.id]])
        self._act = np.array([self._actuator_id(model, n) for n in self._actuators])

    def apply_action(self, data: mujoco.MjData, action: np.ndarray) -> None:
        data.ctrl[self._act] = action

    def read_state(self, data: mujoco.MjData) -> np.ndarray:
        q, v = data.qpos[self._qpos], data.qvel[self._qvel]
        return np.array([q[0], q[1], 0.0, v[0], v[1]])

    def _root_qvel(self, data: mujoco.MjData) -> np.ndarray:
        return data.qvel[self._qvel]

    def set_pose(self, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        data.qpos[self._qpos] = (x, y)
        data.qvel[:] = 0.0
        data.ctrl[:] = 0.0


class SingleIntegrator(_PointRobot):
    """A 2 kg disc on planar slides driven by velocity servos."""
    name = "single_integrator"
    asset = "point_velocity.xml"
    action_names = ("vx", "vy")
    action_units = ("m/s", "m/s")
    action_low = np.array([-1.5, -1.5])
    action_high = np.array([1.5, 1.5])
    _actuators = ("vx", "vy")

    def stop_action(self, state: np.ndarray) -> np.ndarray:
        return np.zeros(2)


class DoubleIntegrator(_PointRobot):
    """A 1 kg disc on planar slides driven by force motors (the action is an acceleration)."""
    name = "double_integrator"
    asset = "point_force.xml"
    action_names = ("ax", "ay")
    action_units = ("m/s^2", "m/s^2")
    commands_acceleration = True
    action_low = np.array([-2.0, -2.0])
    action_high = np.array([2.0, 2.0])
    _actuators = ("fx", "fy")
    control_dt_hint = 0.1

    def stop_action(self, state: np.ndarray) -> np.ndarray:
        """Brake as hard as the bounds allow, without overshooting in one 0.1 s period."""
        return np.clip(-np.asarray(state[3:5]) / self.control_dt_hint,
                       self.action_low, self.action_high)


class Holonomic(_PointRobot):
    """CrowdNav's holonomic robot: a 0.3 m disc whose speed is at most v_pref = 1 m/s.

    Action (2,): speed [m/s] in [0, 1] and direction [rad] in [-pi, pi] (world frame);
    the velocity servos get speed * (cos, sin). A polar action makes CrowdNav's disc of
    admissible velocities an action box. State as the single integrator's."""

    name = "holonomic"
    asset = "point_holonomic.xml"
    radius = 0.3
    action_names = ("speed", "direction")
    action_units = ("m/s", "rad")
    action_low = np.array([0.0, -np.pi])
    action_high = np.array([1.0, np.pi])
    _actuators = ("vx", "vy")

    def apply_action(self, data: mujoco.MjData, action: np.ndarray) -> None:
        data.ctrl[self._act] = velocity_from_polar(action)

    def stop_action(self, state: np.ndarray) -> np.ndarray:
        return np.zeros(2)


def velocity_from_polar(action) -> np.ndarray:
    """(..., 2) (speed, direction) -> (..., 2) planar velocity [m/s]."""
    a = np.asarray(action, dtype=float)
    return a[..., :1] * np.stack([np.cos(a[..., 1]), np.sin(a[..., 1])], axis=-1)


def polar_from_velocity(v, max_speed: float = 1.0) -> np.ndarray:
    """(2,) planar velocity -> (speed, direction), the speed capped at `max_speed`
    (a velocity from a solver that bounds it, e.g. ORCA's float32, may exceed it by
    rounding; callers that can exceed it by more must check first)."""
    v = np.asarray(v, dtype=float)
    return np.array([min(float(np.hypot(v[0], v[1])), max_speed), float(np.arctan2(v[1], v[0]))])
