"""The robots' known analytic kinematics: a desired planar velocity -> an action.

**Only G-PFM may use this module** (the paper's one marked exception to model-free
control); the test suite patches it to raise and checks that every other controller
still completes episodes.

    single integrator   velocity = v_des
    holonomic           (speed, direction) of v_des, the speed capped at v_pref
    double integrator   acceleration = k_v (v_des - v)              (x'' = u)
    dubins              speed = |v_des| cos(e), turn rate = k_h e     (unicycle)
    car                 speed = |v_des| max(cos(e), c_min), steer = atan(L k_h e / max(speed, v_min))
                                                                    (kinematic bicycle; it
                                                                    cannot turn standing still)
e: heading error to v_des; L: the car's wheelbase. Not clipped: the caller decides.
"""
from __future__ import annotations

import numpy as np

from sncbf_mj.robots.car import WHEELBASE
from sncbf_mj.robots.point import polar_from_velocity

MODELED = ("single_integrator", "double_integrator", "dubins", "car", "holonomic")
MIN_STEER_SPEED = 0.3
"""[m/s] the bicycle model's speed floor when converting a yaw rate to a steer angle."""
MIN_TURN_FRACTION = 0.25
"""The car keeps this fraction of the desired speed while turning toward it."""


def velocity_to_action(robot: str, state: np.ndarray, v_des: np.ndarray,
                       heading_gain: float, velocity_gain: float) -> np.ndarray:
    """(m,) action that moves `robot` at state (n,) toward velocity v_des (2,) [m/s]."""
    if robot == "single_integrator":
        return np.asarray(v_des, dtype=float)
    if robot == "holonomic":
        return polar_from_velocity(v_des, max_speed=np.inf)
    if robot == "double_integrator":
        return velocity_gain * (v_des - state[3:5])
    if robot not in ("dubins", "car"):
        raise ValueError(f"no analytic kinematics for robot {robot!r}; known: {MODELED}")
    err = float((np.arctan2(v_des[1], v_des[0]) - state[2] + np.pi) % (2 * np.pi) - np.pi)
    floor = 0.0 if robot == "dubins" else MIN_TURN_FRACTION
    speed = float(np.linalg.norm(v_des)) * max(np.cos(err), floor)
    rate = heading_gain * err
    if robot == "dubins":
        return np.array([speed, rate])
    return np.array([speed, np.arctan2(WHEELBASE * rate, max(speed, MIN_STEER_SPEED))])
