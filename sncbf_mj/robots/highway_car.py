"""The highway's ego: a full-size car (assets/highway_car.xml), the 1/10 car scaled up.

Action  (2,): speed command [m/s] in [0, 40], steering angle [rad] in [-0.5, 0.5].
State   (7,): as the 1/10 car's (robots.car): x, y [m], yaw [rad], forward and lateral
              body velocity [m/s], yaw rate [rad/s], measured steering angle [rad].

About 1,500 kg, 4.7 m long, wheelbase 2.8 m. The rear wheels' velocity servos are
torque-limited, so drive and braking are limited (less when the rear
tyres slip: braking from 30 m/s sheds about 3.5 m/s per second). Deployed controllers do not command it directly: the highway scenario's
meta-actions (scenarios.meta_actions) run a lane-keeping and speed controller on it.
"""
from __future__ import annotations

import numpy as np

from sncbf_mj.robots.car import Car

HIGHWAY_WHEEL_RADIUS = 0.33  # [m]
HIGHWAY_MAX_STEER = 0.5  # [rad]
HIGHWAY_MAX_SPEED = 40.0  # [m/s] (the rear wheels' rate limit, 121.3 rad/s)
HIGHWAY_CAR_LENGTH = 4.7  # [m]
HIGHWAY_CAR_WIDTH = 1.9  # [m]


class HighwayCar(Car):
    """A 4.7 m car with the car's actuation, for the highway scenario."""
    name = "highway_car"
    asset = "highway_car.xml"
    action_low = np.array([0.0, -HIGHWAY_MAX_STEER])
    action_high = np.array([HIGHWAY_MAX_SPEED, HIGHWAY_MAX_STEER])
    radius = float(np.hypot(HIGHWAY_CAR_LENGTH, HIGHWAY_CAR_WIDTH) / 2)  # [m] 2.53
    wheel_radius = HIGHWAY_WHEEL_RADIUS
    max_steer = HIGHWAY_MAX_STEER
