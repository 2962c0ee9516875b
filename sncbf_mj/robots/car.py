"""The ego car: a 1/10-scale car with steered front wheels and driven rear wheels.

Action  (2,): speed command [m/s] in [-1, 2], steering angle [rad] in [-0.4, 0.4].
State   (7,): x, y [m], yaw [rad], forward and lateral body velocity [m/s],
              yaw rate [rad/s], measured steering angle [rad].

The speed command sets the rear wheels' rate (speed / wheel radius); the car's actual
speed follows through wheel-floor friction, with slip and a lag set by the drive
torque limit. Steering is a position servo, so the measured angle lags the command.
"""
from __future__ import annotations

import mujoco
import numpy as np

from sncbf_mj.robots.base import Robot, read_free_base, set_free_base_pose

WHEEL_RADIUS = 0.05  # [m]
WHEELBASE = 0.33  # [m] front to rear axle
MAX_STEER = 0.4  # [rad]


class Car(Robot):
    """The 1/10-scale car: steered front wheels, driven rear wheels, tyre friction."""
    name = "car"
    asset = "car.xml"
    action_names = ("speed", "steer")
    action_units = ("m/s", "rad")
    action_low = np.array([-1.0, -MAX_STEER])
    action_high = np.array([2.0, MAX_STEER])
    state_names = ("x", "y", "yaw", "v_forward", "v_lateral", "yaw_rate", "steer")
    radius = 0.29  # [m] half-diagonal of the 0.50 x 0.29 m footprint
    heading_control = True
    free_base = True
    wheel_radius = WHEEL_RADIUS
    max_steer = MAX_STEER

    def _bind(self, model: mujoco.MjModel) -> None:
        root = self._joint(model, "root")
        self._qpos = int(model.jnt_qposadr[root.id])
        self._qvel = int(model.jnt_dofadr[root.id])
        self._steer_qpos = np.array([model.jnt_qposadr[self._joint(model, n).id]
                                     for n in ("steer_left", "steer_right")])
        self._wheel_dofs = np.array([model.jnt_dofadr[self._joint(model, n).id]
                                     for n in ("wheel_fl", "wheel_fr", "wheel_rl", "wheel_rr")])
        self._steer_act = np.array([self._actuator_id(model, "steer_left"),
                                    self._actuator_id(model, "steer_right")])
        self._drive_act = np.array([self._actuator_id(model, "drive_left"),
                                    self._actuator_id(model, "drive_right")])

    def apply_action(self, data: mujoco.MjData, action: np.ndarray) -> None:
        speed, steer = action
        data.ctrl[self._steer_act] = steer
        data.ctrl[self._drive_act] = speed / self.wheel_radius

    def stop_action(self, state: np.ndarray) -> np.ndarray:
        steer = float(np.clip(state[6], -self.max_steer, self.max_steer))
        return np.array([0.0, steer])

    def _root_qvel(self, data: mujoco.MjData) -> np.ndarray:
        return data.qvel[self._qvel:self._qvel + 6]

    def read_state(self, data: mujoco.MjData) -> np.ndarray:
        steer = 0.5 * (data.qpos[self._steer_qpos[0]] + data.qpos[self._steer_qpos[1]])
        return np.append(read_free_base(data, self._qpos, self._qvel), steer)

    def set_forward_speed(self, data: mujoco.MjData, speed: float) -> None:
        """Give the car (already posed, e.g. by set_pose) a forward speed [m/s] along its
        heading, its wheels rolling without slip; call mj_forward afterwards."""
        yaw = read_free_base(data, self._qpos, self._qvel)[2]
        data.qvel[self._qvel:self._qvel + 2] = speed * np.cos(yaw), speed * np.sin(yaw)
        data.qvel[self._wheel_dofs] = speed / self.wheel_radius

    def set_pose(self, data: mujoco.MjData, x: float, y: float, yaw: float) -> None:
        set_free_base_pose(data, self._qpos, x, y, self.wheel_radius, yaw)
        data.qpos[self._steer_qpos] = 0.0
