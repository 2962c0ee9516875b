"""Each ego robot responds correctly to its controls in MuJoCo physics."""
import numpy as np
import pytest

from conftest import place
from sncbf_mj.controllers.nominal import GoalSeekingController
from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.robots import NAVIGATION_ROBOTS, make_robot


def env_for(robot, **kw):
    return NavigationEnv(NavConfig(robot=robot, n_pedestrians=0, arena_half_size=10.0, **kw))


def test_single_integrator_reaches_its_commanded_velocity():
    env = env_for("single_integrator")
    place(env, start=(-5, -5))
    for _ in range(3):
        obs, _ = env.step([1.2, -0.7])
    assert np.allclose(obs.ego[3:5], [1.2, -0.7], atol=0.01)


def test_double_integrator_accelerates_at_its_commanded_rate():
    env = env_for("double_integrator")
    place(env, start=(-5, -5))
    obs, _ = env.step([1.0, 0.5])
    for _ in range(9):
        obs, _ = env.step([1.0, 0.5])
    # 1 s at (1, 0.5) m/s^2 on 1 kg with 0.05 N s/m drag
    assert np.allclose(obs.ego[3:5], [1.0, 0.5], rtol=0.05)


@pytest.mark.parametrize("v, w", [(0.0, 1.0), (0.5, 1.0), (1.0, -1.5)])
def test_dubins_turns_at_its_commanded_rate(v, w):
    env = env_for("dubins")
    place(env)
    for _ in range(30):
        obs, _ = env.step([v, w])
    assert abs(obs.ego[5] - w) < 0.1 * abs(w), f"yaw rate {obs.ego[5]:.3f} for command {w}"
    assert abs(obs.ego[3] - v) < 0.03


@pytest.mark.parametrize("robot, action", [("dubins", [1.0, 1.0]), ("car", [1.0, 0.3])])
def test_nonholonomic_robots_barely_slide_sideways(robot, action):
    env = env_for(robot)
    place(env)
    lateral = []
    for _ in range(50):
        obs, _ = env.step(action)
        if robot == "car":
            # the chassis centre is L/2 ahead of the rear axle, which is the point that
            # cannot slide: v_lat(centre) = yaw_rate * L / 2
            lateral.append(obs.ego[4] - obs.ego[5] * 0.165)
        else:
            lateral.append(obs.ego[4])
    assert np.max(np.abs(lateral[10:])) < 0.05 * abs(action[0])


@pytest.mark.parametrize("name", sorted(NAVIGATION_ROBOTS))
def test_every_robot_runs_in_the_crowd_and_reaches_a_goal(name):
    # pedestrians that see the robot make way, so a goal-seeker gets through
    env = NavigationEnv(NavConfig(robot=name, n_pedestrians=4, crowd=CrowdConfig(sees_robot=True)))
    obs = env.reset(seed=1)
    ctrl = GoalSeekingController(env.robot)
    for _ in range(200):
        obs, info = env.step(ctrl(obs.ego, obs.goal))
        if info.goal_reached:
            break
    assert info.goal_reached
    r = make_robot(name)
    assert r.state_dim == len(obs.ego) and r.action_dim == len(r.action_low)
    assert np.all(r.action_low < r.action_high) and len(r.action_units) == r.action_dim
    stop = r.stop_action(obs.ego)
    r.check_action(stop)  # the stop action is always within bounds


def test_stop_action_brings_every_robot_to_rest():
    for name in sorted(NAVIGATION_ROBOTS):
        env = env_for(name)
        place(env)
        ctrl = GoalSeekingController(env.robot)
        obs = env.observation()
        for _ in range(15):
            obs, _ = env.step(ctrl(obs.ego, np.array([8.0, 3.0])))
        for _ in range(30):
            obs, _ = env.step(env.robot.stop_action(obs.ego))
        assert np.hypot(obs.ego[3], obs.ego[4]) < 0.02, name
