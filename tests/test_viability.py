"""Viability labels: a state contact labels call safe is unsafe when no plan escapes."""
import numpy as np
import pytest

from conftest import place
from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.training.barrier_data import PairData
from sncbf_mj.training.viability import (GRADE_FLOOR, apply_labels, escape_fractions,
                                        margin_grades, viability_labels)


@pytest.fixture(scope="module")
def env():
    """A car and one pedestrian walking at 1.5 m/s along the x axis towards -x."""
    return NavigationEnv(NavConfig(robot="car", n_pedestrians=1, arena_half_size=10.0,
                                   crowd=CrowdConfig(speed_range=(1.5, 1.5), goals="fixed")))


def head_on(env, car_steps, pedestrian_x):
    """The world after the car drives `car_steps` periods at full speed along +x from
    the origin while the pedestrian, starting at (pedestrian_x, 0), walks at it."""
    place(env, start=(0.0, 0.0), goal=(9.0, 0.0), peds=[(pedestrian_x, 0.0)])
    env.crowd.set_goals(np.array([[-9.0, 0.0]]))
    info = None
    for _ in range(car_steps):
        _, info = env.step([2.0, 0.0])
        assert not info.colliders, "the scene must reach the checked state without contact"
    return env.get_world_state(), info


def one_pair(unsafe=False) -> PairData:
    z = np.zeros((1, 1))
    flags, ints = np.array([unsafe]), np.zeros(1, dtype=int)
    return PairData(z, z, flags, z, z, flags.copy(), ints, ints, ints)


def test_a_car_closing_on_a_walking_pedestrian_is_unsafe_before_contact(env):
    world, info = head_on(env, car_steps=13, pedestrian_x=6.0)
    assert info.clearance > 0.9 and not env.touching(0), "contact labels call it safe"
    assert viability_labels(one_pair(), [world], env, horizon=10, grid=6, progress=False)[0]
    env.set_world_state(world)  # and indeed: holding on, the car meets the pedestrian
    assert any(env.step([2.0, 0.0])[1].colliders for _ in range(10))


def test_a_stopped_car_3_m_from_the_pedestrian_is_safe(env):
    world, _ = head_on(env, car_steps=0, pedestrian_x=3.0)
    assert not viability_labels(one_pair(), [world], env, horizon=10, grid=6, progress=False)[0]


def test_the_same_car_earlier_still_has_an_escape(env):
    world, _ = head_on(env, car_steps=8, pedestrian_x=6.0)
    assert not viability_labels(one_pair(), [world], env, horizon=10, grid=6, progress=False)[0]


def test_pairs_already_unsafe_are_not_checked(env):
    world, _ = head_on(env, car_steps=13, pedestrian_x=6.0)
    assert not viability_labels(one_pair(unsafe=True), [world], env, 10, 6, progress=False)[0]


def test_a_doomed_pair_makes_its_predecessor_s_next_state_unsafe():
    n = 3
    z = np.zeros((n, 1))
    pairs = PairData(z, z, np.zeros(n, bool), z, z, np.zeros(n, bool),
                     world=np.arange(n), pedestrian=np.zeros(n, int), episode=np.zeros(n, int))
    out = apply_labels(pairs, np.array([False, False, True]))
    assert out.unsafe.tolist() == [False, False, True]
    assert out.unsafe2.tolist() == [False, True, False]


@pytest.fixture(scope="module")
def car_dynamics():
    from sncbf_mj.common.paths import REPO_DIR
    from sncbf_mj.models.dynamics_checkpoint import load_dynamics
    return load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")[0]


def head_on_log(env, steps: int):
    """Pairs (ego state, pedestrian 0's history) and worlds of every period while the
    car drives at full speed along +x at the pedestrian walking at it from 6 m."""
    place(env, start=(0.0, 0.0), goal=(9.0, 0.0), peds=[(6.0, 0.0)])
    env.crowd.set_goals(np.array([[-9.0, 0.0]]))
    xs, hs, worlds = [], [], []
    for _ in range(steps):
        obs = env.observation()
        xs.append(obs.ego), hs.append(obs.obstacles_world[0]), worlds.append(env.get_world_state())
        env.step([2.0, 0.0])
    n = len(xs)
    flags, zeros = np.zeros(n, dtype=bool), np.zeros(n, dtype=int)
    x, h = np.array(xs), np.array(hs)
    return PairData(x, h, flags, x, h, flags.copy(), np.arange(n), zeros, zeros), worlds


def test_escape_fractions_fall_as_the_car_closes_on_the_pedestrian(env, car_dynamics):
    pairs, worlds = head_on_log(env, 20)
    reach = env.physics.robot_reach + env.obstacle_radius()
    f = escape_fractions(pairs, worlds, env.robot, car_dynamics, reach, horizon=10, grid=6, near=6.0)
    assert f[0] == 1.0  # 6 m apart: every constant action keeps clear for 1 s
    assert f[13] < 0.5 * f[8] and f[8] < 1.0, f  # closing at 3.5 m/s: fewer escapes left
    assert np.all(np.diff(f[:14]) <= 1e-9), f
    assert not viability_labels(pairs.subset(np.arange(20) == 8), worlds, env, 10, 6, progress=False)[0]


def test_pairs_beyond_the_near_distance_keep_the_full_grade(env, car_dynamics):
    pairs, worlds = head_on_log(env, 14)
    reach = env.physics.robot_reach + env.obstacle_radius()
    f = escape_fractions(pairs, worlds, env.robot, car_dynamics, reach, 10, 6, near=0.0)
    assert np.all(f == 1.0)
    assert margin_grades(np.array([0.0, 0.1, 0.5, 1.0]), 0.5).tolist() == [GRADE_FLOOR, 0.2, 1.0, 1.0]
