"""Navigation environment: seeds, save/restore, observations, bad input, culling."""
import gymnasium as gym
import numpy as np
import pytest

from conftest import place, standing_crowd
from sncbf_mj.controllers.nominal import GoalSeekingController
from sncbf_mj.scenarios.gym_env import GymNavigationEnv
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.robots import make_robot
from sncbf_mj.sim.physics import n_substeps_for


def rollout(env, seed, steps=30):
    obs = env.reset(seed=seed)
    ctrl = GoalSeekingController(env.robot)
    ego, peds = [], []
    for _ in range(steps):
        obs, _ = env.step(ctrl(obs.ego, obs.goal))
        ego.append(obs.ego)
        peds.append(obs.obstacles_world[:, -1, :2])
    return np.array(ego), np.array(peds)


def test_same_seed_same_trajectories_different_seed_different():
    env = NavigationEnv(NavConfig(n_pedestrians=8))
    a_ego, a_ped = rollout(env, 5)
    b_ego, b_ped = rollout(NavigationEnv(NavConfig(n_pedestrians=8)), 5)
    c_ego, c_ped = rollout(env, 6)
    assert np.array_equal(a_ego, b_ego) and np.array_equal(a_ped, b_ped)
    assert not np.allclose(a_ego, c_ego) and not np.allclose(a_ped, c_ped)


def test_restoring_a_state_and_repeating_an_action_is_exact():
    env = NavigationEnv(NavConfig(n_pedestrians=10))
    obs = env.reset(seed=1)
    for _ in range(15):
        obs, _ = env.step([1.0, 0.2])
    saved = env.get_world_state()
    first, info1 = env.step([1.5, -0.3])
    for _ in range(5):  # wander off, including pedestrians drawing new goals
        env.step([2.0, 0.4])
    env.set_world_state(saved)
    env.step([0.0, 0.1])  # a different action from the same state
    env.set_world_state(saved)
    again, info2 = env.step([1.5, -0.3])
    assert np.array_equal(first.ego, again.ego)
    assert np.array_equal(first.obstacles_world, again.obstacles_world)
    assert info1.time == info2.time


def test_observation_is_in_the_robot_frame():
    env = NavigationEnv(NavConfig(n_pedestrians=2, history_len=4, crowd=standing_crowd()))
    # robot facing +y; one pedestrian 2 m north (ahead), one 2 m east (to its right)
    obs = place(env, yaw=np.pi / 2, peds=[(0.0, 2.0), (2.0, 0.0)])
    assert obs.obstacles.shape == (2, 4, 4)
    assert np.allclose(obs.obstacles[0, -1, :2], [2.0, 0.0], atol=1e-9)
    assert np.allclose(obs.obstacles[1, -1, :2], [0.0, -2.0], atol=1e-9)
    assert np.allclose(obs.obstacles_world[1, -1, :2], [2.0, 0.0])


def test_history_holds_the_last_k_states_oldest_first():
    env = NavigationEnv(NavConfig(n_pedestrians=3, history_len=5))
    env.reset(seed=2)
    positions = []
    for _ in range(7):
        obs, _ = env.step([0.0, 0.0])
        positions.append(env.physics.pedestrian_xy())
    assert np.allclose(obs.obstacles_world[:, :, :2], np.stack(positions[-5:], axis=1))
    # velocities are the ORCA velocities that moved the bodies
    assert np.allclose(obs.obstacles_world[:, -1, 2:] * 0.1,
                       positions[-1] - positions[-2], atol=1e-9)


def test_contact_culling_changes_nothing():
    runs = []
    for cull in (True, False):
        env = NavigationEnv(NavConfig(n_pedestrians=30, cull_contacts=cull))
        obs = env.reset(seed=4)
        ctrl = GoalSeekingController(env.robot)
        log = []
        for _ in range(80):
            obs, info = env.step(ctrl(obs.ego, obs.goal))
            log.append((obs.ego.copy(), [(c.pedestrian, c.substep) for c in info.contacts]))
        runs.append(log)
    assert any(contacts for _, contacts in runs[0]), "the seed should give some contacts"
    for (e1, c1), (e2, c2) in zip(*runs):
        assert np.array_equal(e1, e2) and c1 == c2


@pytest.mark.parametrize("action, message", [
    ([np.nan, 0.0], "NaN"),
    ([1.0], "shape"),
    ([[1.0, 0.0]], "shape"),
    ([1.0, 0.9], "out of bounds"),
])
def test_bad_actions_are_clear_errors(action, message):
    env = NavigationEnv(NavConfig(n_pedestrians=1))
    env.reset(seed=0)
    with pytest.raises(ValueError, match=message):
        env.step(action)


def test_unknown_robot_and_bad_timing_are_clear_errors():
    with pytest.raises(ValueError, match="unknown robot 'tank'; choose one of"):
        make_robot("tank")
    with pytest.raises(ValueError, match="unknown robot"):
        NavigationEnv(NavConfig(robot="tank"))
    with pytest.raises(ValueError, match="not a whole number of physics steps"):
        n_substeps_for(0.1, 0.003)
    assert n_substeps_for(0.1, 0.005) == 20
    with pytest.raises(RuntimeError, match="reset"):
        NavigationEnv(NavConfig(n_pedestrians=1)).step([0.0, 0.0])


def test_gymnasium_wrapper_passes_the_env_checker():
    from gymnasium.utils.env_checker import check_env
    env = GymNavigationEnv(NavConfig(n_pedestrians=3))
    check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
    assert isinstance(env, gym.Env) and "collision" in info
