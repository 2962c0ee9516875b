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
    return env, env._obs(o)


def test_far_pedestrians_in_any_order_give_the_same_observation():
    near = [(1.5, 0.0), (0.0, 2.0), (-1.0, -1.2)]
    far = [(3.5, 3.5), (-3.5, 3.0), (3.0, -3.5)]
    _, a = placed(near + far)
    _, b = placed(far[::-1] + [near[1], near[2], near[0]])
    for key in a:
        np.testing.assert_array_equal(a[key], b[key])
    # nearest first, robot frame: the pedestrian 1.0 m ahead-left is the first row
    d = np.linalg.norm(a["pedestrians"][:, -1, :2], axis=1)
    assert np.all(np.diff(d) >= 0) and a["mask"].tolist() == [1, 1, 1]


def test_padding_is_zero_and_masked_and_never_empty():
    env, o = placed([(1.5, 0.0)], nearest=4)
    assert o["mask"].tolist() == [1, 0, 0, 0]
    assert np.all(o["pedestrians"][1:] == 0.0) and np.any(o["pedestrians"][0] != 0.0)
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


def test_bad_settings_are_clear_errors():
    with pytest.raises(ValueError, match="RLInterface.nearest"):
        GymNavigationEnv(robot="car", nearest=0)
    with pytest.raises(ValueError, match="history_len"):
        GymNavigationEnv(robot="car", history=9).reset(seed=0)
    with pytest.raises(ValueError, match="either config or NavConfig overrides"):
        GymNavigationEnv(NavConfig(), time_limit=3.0)


@pytest.mark.parametrize("clone", [pickle.loads, copy.deepcopy], ids=["pickle", "deepcopy"])
def test_a_running_env_clones_and_continues_identically(clone):
    env = GymNavigationEnv(robot="car", n_pedestrians=6)
    env.reset(seed=3)
    a = np.float32([0.6, 0.1])
    for _ in range(5):
        env.step(a)
    twin = clone(pickle.dumps(env)) if clone is pickle.loads else clone(env)
    for _ in range(5):
        o1, r1, d1, t1, _ = env.step(a)
        o2, r2, d2, t2, _ = twin.step(a)
        assert r1 == r2 and d1 == d2 and t1 == t2
        for key in o1:
            np.testing.assert_array_equal(o1[key], o2[key])
    # a new episode from the clone's generator is the original's
    np.testing.assert_array_equal(env.reset()[0]["goal"], twin.reset()[0]["goal"])


def test_pedestrians_beyond_the_sensing_radius_are_padding():
    env = GymNavigationEnv(NavConfig(n_pedestrians=2, crowd=standing_crowd()), nearest=3,
                           history=2, sensing_radius=2.0)
    env.reset(seed=0)
    o = env._obs(place(env.env, start=(0.0, 0.0), goal=(3.0, 1.0), peds=[(1.5, 0.0), (0.0, 2.5)]))
    assert o["mask"].tolist() == [1, 0, 0] and np.all(o["pedestrians"][1:] == 0.0)


@pytest.mark.parametrize("robot, ego", [
    ("car", [0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0]),           # body frame: 1 m/s forward
    ("double_integrator", [0.0, 0.0, np.pi / 2, 0.0, 1.0]),  # world frame: 1 m/s along +y
])
def test_approach_features_give_the_constant_velocity_closest_approach(robot, ego):
    from sncbf_mj.robots import make_robot
    from sncbf_mj.scenarios.base import Observation
    from sncbf_mj.scenarios.rl_interface import RLInterface
    ego = np.array(ego)
    c, s = np.cos(ego[2]), np.sin(ego[2])
    ahead, left = np.array([c, s]), np.array([-s, c])
    # head-on at 4 m, walking towards the robot at 1 m/s; one 3 m to the left moving with it
    head_on = np.r_[4.0 * ahead, -1.0 * ahead]
    alongside = np.r_[3.0 * left, 1.0 * ahead]
    world = np.stack([np.tile(head_on, (2, 1)), np.tile(alongside, (2, 1))])
    iface = RLInterface(make_robot(robot), nearest=3, history=2, approach_features=True)
    o = iface.observation(Observation(ego, np.zeros(2), world))
    np.testing.assert_allclose(o["approach"][0], [3.0, 0.0, 0.0, 3.0], atol=1e-6)
    np.testing.assert_allclose(o["approach"][1], [4.0, 2.0, 2.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(o["approach"][2], [5.0, 0.0, 5.0, 5.0])  # padding: far, never closer
    assert iface.observation_space.contains(o)
    plain = RLInterface(make_robot(robot), nearest=3, history=2)
    assert "approach" not in plain.observation(Observation(ego, np.zeros(2), world))


def test_approach_features_travel_through_the_env_and_its_pickle():
    env = GymNavigationEnv(robot="dubins", n_pedestrians=3, approach_features=True)
    obs, _ = env.reset(seed=1)
    assert obs["approach"].shape == (6, 4) and env.observation_space.contains(obs)
    clone = pickle.loads(pickle.dumps(env))
    a = np.zeros(2, np.float32)
    np.testing.assert_array_equal(env.step(a)[0]["approach"], clone.step(a)[0]["approach"])
