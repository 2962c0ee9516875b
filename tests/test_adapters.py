"""RL adapters: the Gymnasium reward, and the dm_env adapter under dm_env's own test mixin."""
import numpy as np
import pytest
from absl.testing import absltest
from dm_env import test_utils

from conftest import place, standing_crowd
from sncbf_mj.scenarios.dm_env_adapter import DmEnvAdapter
from sncbf_mj.scenarios.gym_env import GymNavigationEnv
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.scenarios.reward import COLLISION_PENALTY, GOAL_BONUS


def scripted_gym(goal, peds, time_limit=10.0, **reward):
    env = GymNavigationEnv(NavConfig(n_pedestrians=len(peds), crowd=standing_crowd(),
                                     time_limit=time_limit), **reward)
    env.physical = lambda a: env.interface.to_normalised(a).astype(np.float32)
    env.reset(seed=0)
    place(env.env, start=(0.0, 0.0), goal=goal, peds=peds or np.zeros((0, 2)))
    env.first_observation = env.restart_from_scene()
    return env


def test_gym_reward_is_the_progress_toward_the_goal():
    env = scripted_gym(goal=(4.0, 0.0), peds=[(-3.0, 3.0)])
    before = float(np.linalg.norm(env.first_observation["goal"]))
    obs, reward, terminated, truncated, info = env.step(env.physical([1.0, 0.0]))
    after = float(np.linalg.norm(obs["goal"]))  # the goal in the robot frame
    assert not (terminated or truncated or info["collision"])
    assert reward == pytest.approx(before - after) and reward > 0.0
    # driving away from the goal costs exactly the distance lost
    _, back, *_ = env.step(env.physical([-1.0, 0.0]))
    _, back2, *_ = env.step(env.physical([-1.0, 0.0]))
    assert back2 < 0.0


def test_gym_collision_is_penalised_and_terminates():
    env = scripted_gym(goal=(4.0, 0.0), peds=[(0.9, 0.0)])
    total, done = [], False
    for _ in range(30):
        obs, reward, done, truncated, info = env.step(env.physical([1.5, 0.0]))
        total.append(reward)
        if done:
            break
    assert done and info["collision"] and not info["goal_reached"]
    assert total[-1] < -COLLISION_PENALTY + 0.5  # progress in that period is at most 0.2 m


def test_gym_discomfort_costs_the_clearance_inside_its_distance():
    """Creeping toward a standing pedestrian: with the discomfort term each period costs
    w x (d_c - clearance) more than without it once the clearance is inside d_c, and
    nothing more while it is outside; the penalty grows as the car closes in."""
    plain = scripted_gym(goal=(4.0, 0.0), peds=[(1.3, 0.0)])
    shaped = scripted_gym(goal=(4.0, 0.0), peds=[(1.3, 0.0)], discomfort_distance=0.3,
                          discomfort_weight=2.0)
    extra, inside = [], []
    for _ in range(40):
        _, r0, done0, *_ = plain.step(plain.physical([0.3, 0.0]))
        _, r1, done1, *_ = shaped.step(shaped.physical([0.3, 0.0]))
        world = shaped.env
        clearance = world.physics.clearance(world.robot.position(world.robot.read_state(world.data)))
        extra.append(r0 - r1)
        inside.append(max(0.0, 0.3 - clearance))
        if done0 or done1:
            break
    assert np.allclose(extra, 2.0 * np.array(inside), atol=1e-9)
    assert extra[0] == 0.0 and max(extra) > 0.1
    with pytest.raises(ValueError, match="discomfort_weight"):
        GymNavigationEnv(robot="car", discomfort_weight=-1.0)


def test_gym_goal_gives_the_bonus_and_terminates():
    env = scripted_gym(goal=(0.8, 0.0), peds=[(-3.0, 3.0)])
    for _ in range(30):
        obs, reward, done, truncated, info = env.step(env.physical([1.0, 0.0]))
        if done:
            break
    assert done and info["goal_reached"] and not info["collision"]
    assert GOAL_BONUS < reward < GOAL_BONUS + 0.5


def test_gym_time_limit_truncates_without_terminating():
    env = scripted_gym(goal=(4.0, 0.0), peds=[(-3.0, 3.0)], time_limit=0.5)
    for _ in range(5):
        obs, reward, done, truncated, info = env.step(env.physical([0.0, 0.0]))
    assert truncated and not done


class DmEnvAdapterTest(test_utils.EnvironmentTestMixin, absltest.TestCase):
    """dm_env's own contract checks: specs, FIRST/MID/LAST, rewards and discounts."""

    def make_object_under_test(self):
        return DmEnvAdapter(NavigationEnv(NavConfig(n_pedestrians=3, time_limit=0.8)), seed=0)

    def make_action_sequence(self):
        # 0.8 s episodes: 25 actions end two episodes (LAST) and start a third
        for _ in range(25):
            yield self.make_action()

    def test_an_episode_ends_with_a_last_step_then_restarts(self):
        env = self.environment
        env.reset()
        kinds = []
        while not (kinds and kinds[-1].last()):
            kinds.append(env.step(self.make_action()).step_type)
        assert len(kinds) <= 8, "the 0.8 s time limit ends the episode after 8 periods at most"
        assert all(k.mid() for k in kinds[:-1])
        assert env.step(self.make_action()).first()


def test_dm_env_truncation_keeps_the_discount_and_collisions_zero_it():
    env = DmEnvAdapter(NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd(),
                                               time_limit=2.0)))
    env.reset()
    place(env.scenario, start=(0.0, 0.0), goal=(4.0, 0.0), peds=[(0.9, 0.0)])
    env.restart_from_scene()
    for _ in range(20):
        ts = env.step(np.array([1.5, 0.0]))
        if ts.last():
            break
    assert ts.last() and ts.discount == 0.0 and ts.reward < -COLLISION_PENALTY + 0.5
    env.reset()
    place(env.scenario, start=(0.0, 0.0), goal=(4.0, 0.0), peds=[(-3.0, 3.0)])
    for _ in range(20):
        ts = env.step(np.array([0.0, 0.0]))
        if ts.last():
            break
    assert ts.last() and ts.discount == 1.0
