"""The car's physics: steady speed, velocity consistency, turning radius, stability."""
import itertools

import numpy as np
import pytest

from conftest import place
from sncbf_mj.robots.car import WHEELBASE
from sncbf_mj.robots.base import yaw_from_quat


def drive(env, action, steps):
    states = []
    for _ in range(steps):
        obs, _ = env.step(action)
        states.append(obs.ego)
    return np.array(states)


def test_straight_driving_reaches_a_steady_speed(make_env):
    env = make_env(arena_half_size=10.0)
    place(env, start=(-8.0, 0.0))
    s = drive(env, [1.0, 0.0], 40)  # 4 s
    tail = s[-10:, 3]
    assert np.ptp(tail) < 0.01, "speed is steady over the last second"
    # rolling without much slip: within 5% of the commanded 1 m/s
    assert abs(tail.mean() - 1.0) < 0.05
    assert np.all(np.abs(s[:, 1]) < 0.01), "a straight command drives straight"


def test_reported_velocity_matches_finite_difference_of_positions(make_env):
    env = make_env(control_dt=0.005)
    place(env)
    s = drive(env, [1.5, 0.3], 400)  # 2 s of accelerating and turning
    dt = 0.005
    fd = (s[2:, :2] - s[:-2, :2]) / (2 * dt)  # central difference [m/s]
    yaw = s[1:-1, 2]
    c, sn = np.cos(yaw), np.sin(yaw)
    v_world = np.stack([c * s[1:-1, 3] - sn * s[1:-1, 4], sn * s[1:-1, 3] + c * s[1:-1, 4]], 1)
    err = np.linalg.norm(fd - v_world, axis=1)
    assert np.max(err[20:]) < 0.02 * np.max(np.linalg.norm(v_world, axis=1))
    # The yaw rate carries chassis vibration at the substep scale, so compare its
    # integral with the heading change instead of differentiating the heading.
    dyaw = np.unwrap(s[:, 2]) - s[0, 2]
    integral = np.concatenate([[0.0], np.cumsum(0.5 * (s[1:, 5] + s[:-1, 5]) * dt)])
    assert np.max(np.abs(integral - dyaw)) < 0.02 * np.max(np.abs(dyaw))


@pytest.mark.parametrize("steer", [0.2, 0.4])
def test_turning_circle_agrees_with_the_wheelbase(make_env, steer):
    env = make_env(arena_half_size=10.0)
    place(env)
    s = drive(env, [0.5, steer], 150)[50:]  # drop the first 5 s of transient
    p = s[:, :2]
    A = np.c_[2 * p, np.ones(len(p))]
    cx, cy, k = np.linalg.lstsq(A, (p ** 2).sum(1), rcond=None)[0]
    radius = np.sqrt(k + cx ** 2 + cy ** 2)
    # Kinematic bicycle: the rear axle turns on R = L / tan(delta); the chassis centre,
    # L/2 ahead of it, on sqrt(R^2 + (L/2)^2). delta is the measured steering angle.
    delta = s[:, 6].mean()
    expected = np.hypot(WHEELBASE / np.tan(delta), WHEELBASE / 2)
    # 10%: both front wheels share one angle (no Ackermann linkage), so the inner and
    # outer wheels scrub and the car understeers; seen here: 5-7% wider than kinematic.
    assert abs(radius / expected - 1.0) < 0.10
    assert radius > expected * 0.99, "friction makes the car understeer, never oversteer"


def test_sixty_seconds_of_full_throttle_and_full_steer_is_stable(make_env):
    env = make_env(arena_half_size=30.0)
    speed = env.robot.action_low[0], env.robot.action_high[0]
    steer = env.robot.action_low[1], env.robot.action_high[1]
    for action in itertools.product(speed, steer):
        place(env, goal=(10.0, 0.0))
        for _ in range(600):
            obs, _ = env.step(action)
            quat = env.data.qpos[3:7]
            # body z axis stays up: no flip
            w, x, y, z = quat
            up = 1 - 2 * (x * x + y * y)
            assert up > 0.95, f"car tipped over under {action}"
        assert np.all(np.isfinite(env.data.qpos)) and np.all(np.isfinite(env.data.qvel))
        assert abs(obs.ego[5]) > 0.5, "the car is still turning"


def test_yaw_from_quaternion():
    for yaw in (-3.0, -1.0, 0.0, 0.5, 3.1):
        q = np.array([np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)])
        assert np.isclose(yaw_from_quat(q), yaw)
