"""highway-env's five meta-actions (plus a brake) and the low-level driver that runs them
on the physical car.

A meta-action changes the driver's two targets, a lane and a speed; the driver then
steers and drives the car toward them every control period (0.1 s) for the whole
decision period (1 s). Indices 0-4 are highway-env's DiscreteMetaAction
(ACTIONS_ALL): LANE_LEFT and LANE_RIGHT move the target lane by one, and are IDLE at
the road's edge, as in highway-env; FASTER and SLOWER move the target speed through
TARGET_SPEEDS (highway-env's MDPVehicle.DEFAULT_TARGET_SPEEDS). Index 5, BRAKE, is
ours (the paper's SN-CBF adds braking to DQN's five): the target speed becomes the
measured speed minus BRAKE_STEP, so repeated brakes slow the car to any speed and
IDLE then holds it; FASTER after a brake goes to the next TARGET_SPEEDS value up.

The driver is feedback on the measured state only (no model of the car): the
heading reference points at the target lane's centre line and the steering angle
tracks a yaw-rate reference bounded by a lateral-acceleration limit; the speed command
is the target speed (the rear wheels' velocity servos, robots.highway_car).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncbf_mj.common.validation import check_real
from sncbf_mj.robots.highway_car import HIGHWAY_MAX_STEER

META_ACTIONS = ("LANE_LEFT", "IDLE", "LANE_RIGHT", "FASTER", "SLOWER", "BRAKE")
LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER, BRAKE = range(6)
DQN_ACTIONS = META_ACTIONS[:5]
"""highway-env's DiscreteMetaAction set (what DQN chooses from)."""
TARGET_SPEEDS = (20.0, 25.0, 30.0)  # [m/s]
BRAKE_STEP = 8.0  # [m/s] more than the car sheds in one decision (about 3.5 m/s^2 from the rear wheels)
WHEELBASE = 2.8  # [m] assets/highway_car.xml


def check_meta_action(action) -> int:
    """The meta-action as an int index, or ValueError naming the valid ones."""
    try:
        a = int(action)
    except (TypeError, ValueError):
        a = -1
    if a != action or not 0 <= a < len(META_ACTIONS):
        raise ValueError(f"unknown meta-action {action!r}; choose an index 0-5 of "
                         f"{dict(enumerate(META_ACTIONS))}")
    return a


@dataclass(frozen=True)
class Targets:
    lane: int
    speed: float  # [m/s]


def apply_meta_action(t: Targets, action: int, lanes: int, measured_speed: float) -> Targets:
    """The driver's targets after `action` (checked)."""
    a = check_meta_action(action)
    if a == LANE_LEFT:
        return Targets(max(t.lane - 1, 0), t.speed)
    if a == LANE_RIGHT:
        return Targets(min(t.lane + 1, lanes - 1), t.speed)
    if a == FASTER:
        up = [s for s in TARGET_SPEEDS if s > t.speed + 1e-9]
        return Targets(t.lane, up[0] if up else TARGET_SPEEDS[-1])
    if a == SLOWER:
        down = [s for s in TARGET_SPEEDS if s < t.speed - 1e-9]
        return Targets(t.lane, down[-1] if down else min(t.speed, TARGET_SPEEDS[0]))
    if a == BRAKE:
        return Targets(t.lane, max(0.0, measured_speed - BRAKE_STEP))
    return t


@dataclass(frozen=True)
class DriverConfig:
    lateral_time: float = 1.2
    """[s] the heading reference closes the lateral error in about this time."""
    max_heading: float = 0.12
    """[rad] largest heading reference relative to the road."""
    heading_time: float = 0.35
    """[s] time constant of the yaw-rate reference."""
    max_lateral_acc: float = 3.0
    """[m/s^2] bound on speed x yaw-rate reference."""
    yaw_rate_gain: float = 0.05
    """[rad per rad/s] steering feedback on the yaw-rate error."""

    def __post_init__(self):
        for name in ("lateral_time", "max_heading", "heading_time", "max_lateral_acc"):
            check_real(f"DriverConfig.{name}", getattr(self, name), low=0.0, low_open=True)
        check_real("DriverConfig.yaw_rate_gain", self.yaw_rate_gain, low=0.0)


def driver_action(state: np.ndarray, target_y: float, target_speed: float,
                  cfg: DriverConfig = DriverConfig()) -> np.ndarray:
    """(2,) the car's low-level action (speed command [m/s], steering [rad]) from its
    measured state (7,) (robots.highway_car) and the targets."""
    y, yaw, v, yaw_rate = state[1], state[2], max(float(state[3]), 1.0), state[5]
    heading_ref = np.clip(np.arctan((target_y - y) / (cfg.lateral_time * max(v, 5.0))),
                          -cfg.max_heading, cfg.max_heading)
    rate_limit = cfg.max_lateral_acc / v
    rate_ref = np.clip((heading_ref - yaw) / cfg.heading_time, -rate_limit, rate_limit)
    steer = np.arctan(WHEELBASE * rate_ref / v) + cfg.yaw_rate_gain * (rate_ref - yaw_rate)
    return np.array([float(target_speed), float(np.clip(steer, -HIGHWAY_MAX_STEER, HIGHWAY_MAX_STEER))])
