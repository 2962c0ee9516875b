"""The RL interface: fixed-size, order-free observations; normalised actions; pickling."""
import copy
import pickle
import warnings

import gymnasium
import numpy as np
import pytest

import sncbf_mj  # noqa: F401  (registers sncbf_mj/Navigation-v0)
from conftest import place, standing_crowd
from sncbf_mj.scenarios.gym_env import ENV_ID, GymNavigationEnv
from sncbf_mj.scenarios.navigation import NavConfig


def placed(peds, nearest=3, yaw=0.3):
    env = GymNavigationEnv(NavConfig(n_pedestrians=len(peds), crowd=standing_crowd()),
                           nearest=nearest, history=2)
    env.reset(seed=0)
    o = place(env.env, start=(0.5, -0.5), yaw=yaw, goal=(3.0, 1.0), peds=peds)
    return env, env.interface.observation(o, env.env.n_movers)


def test_far_pedestrians_in_any_order_give_the_same_observation():
    near = [(1.5, 0.0), (0.0, 2.0), (-1.0, -1.2)]
    far = [(3.5, 3.5), (-3.5, 3.0), (3.0, -3.5)]
    env, a = placed(near + far)
    _, b = placed(far[::-1] + [near[1], near[2], near[0]])
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    # nearest first, robot frame: the pedestrian 1.0 m ahead-left is the first row
    d = np.linalg.norm(env.interface.pedestrian_states(a)[:, -1, :2], axis=1)
    assert np.all(np.diff(d) >= 0) and a["mask"].tolist() == [1, 1, 1]


def test_padding_is_zero_and_masked_and_never_empty():
    env, o = placed([(1.5, 0.0)], nearest=4)
    assert o["mask"].tolist() == [1, 0, 0, 0]
    rows = env.interface.pedestrian_states(o)
    assert np.all(rows[1:] == 0.0) and np.any(rows[0] != 0.0)
    empty = GymNavigationEnv(robot="car", n_pedestrians=0)
    obs, _ = empty.reset(seed=0)
    assert all(v.size > 0 for v in obs.values()) and obs["mask"].sum() == 0
    assert empty.observation_space.contains(obs)


def test_goal_is_in_the_robot_frame():
    _, o = placed([(1.5, 0.0)], yaw=np.pi / 2)  # facing +y, goal at (+2.5, +1.5) relative
    np.testing.assert_allclose(o["goal"], [1.5, -2.5], atol=1e-6)


def test_registered_env_passes_the_checker_without_warnings():
    from gymnasium.utils.env_checker import check_env
    env = gymnasium.make(ENV_ID, robot="dubins", n_pedestrians=3)
    assert env.spec.id == ENV_ID
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    assert env.action_space.low.tolist() == [-1, -1] and env.action_space.high.tolist() == [1, 1]
    assert env.spec.max_episode_steps == env.unwrapped.max_episode_steps == 250


def test_stable_baselines3s_checker_finds_no_image_and_warns_of_nothing():
    from stable_baselines3.common.env_checker import check_env
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(GymNavigationEnv(robot="car", n_pedestrians=2), warn=True)


def test_the_registered_time_limit_is_the_scenarios_own():
    env = gymnasium.make(ENV_ID, robot="single_integrator", n_pedestrians=0)
    env.reset(seed=0)
    steps, truncated, done = 0, False, False
    while not (truncated or done):  # standing still: only the time limit ends it
        _, _, done, truncated, _ = env.step(np.zeros(2, np.float32))
        steps += 1
    assert truncated and not done and steps == env.unwrapped.max_episode_steps == 250
