"""Dubins car, realised as a differential-drive base with two driven wheels and casters.

Action (2,): forward speed v [m/s] in [-0.5, 1.5], turn rate w [rad/s] in [-2, 2].
State  (6,): x, y [m], yaw [rad], forward and lateral velocity [m/s], yaw rate [rad/s].
Wheel rates are (v -/+ w * track / 2) / r; friction between the wheels and the floor
gives the unicycle's no-side-slip constraint.
"""
from __future__ import annotations

import mujoco
import numpy as np

from sncbf_mj.robots.base import Robot, read_free_base, set_free_base_pose

WHEEL_RADIUS = 0.05  # [m]
TRACK = 0.30  # [m] distance between the wheels
AXLE_HEIGHT = 0.05  # [m]


class Dubins(Robot):
    """A differential-drive base: 2 driven wheels and 2 ball casters."""
    name = "dubins"
    asset = "diff_drive.xml"
    action_names = ("speed", "turn_rate")
    action_units = ("m/s", "rad/s")
    action_low = np.array([-0.5, -2.0])
    action_high = np.array([1.5, 2.0])
    state_names = ("x", "y", "yaw", "v_forward", "v_lateral", "yaw_rate")
    radius = 0.2
    heading_control = True
    free_base = True

    def _bind(self, model: mujoco.MjModel) -> None:
        root = self._joint(model, "root")
        self._qpos = int(model.jnt_qposadr[root.id])
        self._qvel = int(model.jnt_dofadr[root.id])
        self._act = np.array([self._actuator_id(model, "drive_left"),
                              self._actuator_id(model, "drive_right")])

    def apply_action(self, data: mujoco.MjData, action: np.ndarray) -> None:
        v, w = action
        data.ctrl[self._act] = ((v - w * TRACK / 2) / WHEEL_RADIUS,
                                (v + w * TRACK / 2) / WHEEL_RADIUS)

    def stop_action(self, state: np.ndarray) -> np.ndarray:
        return np.zeros(2)

    def _root_qvel(self, data: mujoco.MjData) -> np.ndarray:
        return data.qvel[self._qvel:self._qvel + 6]

    def read_state(self, data: mujoco.MjData) -> np.ndarray:
        return read_free_base(data, self._qpos, self._qvel)

    def set_pose(self, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        set_free_base_pose(data, self._qpos, x, y, AXLE_HEIGHT, yaw)


class Unicycle(Dubins):
    """CrowdNav's unicycle robot: the Dubins base with a 0.3 m chassis, forward speed in
    [0, v_pref = 1] m/s (CrowdNav's unicycle never reverses) and turn rate in
    [-pi, pi] rad/s (CrowdNav's SARL rotates at most pi/4 per 0.25 s step)."""

    name = "unicycle"
    asset = "diff_drive_crowdnav.xml"
    action_low = np.array([0.0, -np.pi])
    action_high = np.array([1.0, np.pi])
    radius = 0.3
