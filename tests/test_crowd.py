"""The ORCA crowd: goals, separation and non-overlapping spawn."""
import numpy as np
import pytest

from sncbf_mj.movers.orca import CrowdConfig, OrcaCrowd
from sncbf_mj.movers.spawn import sample_separated
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv


def test_sparse_crowd_reaches_goals_without_pedestrians_overlapping():
    env = NavigationEnv(NavConfig(n_pedestrians=6, arena_half_size=5.0))
    env.reset(seed=3)
    r = env.config.crowd.radius
    reached = np.zeros(6, dtype=int)
    goals = env.crowd.goal.copy()
    min_sep = np.inf
    for _ in range(300):  # 30 s
        env.step(env.robot.stop_action(env.robot.read_state(env.data)))
        changed = np.any(env.crowd.goal != goals, axis=1)
        reached += changed
        goals = env.crowd.goal.copy()
        p = env.physics.pedestrian_xy()
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(6) * 1e9
        min_sep = min(min_sep, d.min())
    assert np.all(reached >= 1), f"goals reached per pedestrian: {reached}"
    assert min_sep > 2 * r - 0.02, f"closest approach {min_sep:.3f} m"


def test_preferred_velocity_points_at_goal_with_preferred_speed():
    crowd = OrcaCrowd(2, 5.0, 0.1, CrowdConfig(speed_range=(1.0, 1.0)))
    crowd.reset(np.random.default_rng(0), np.array([[0.0, 0.0], [3.0, 3.0]]))
    crowd.goal = np.array([[3.0, 4.0], [3.0, 3.05]])
    v = crowd.preferred_velocity()
    assert np.allclose(v[0], [0.6, 0.8])
    assert np.allclose(v[1], [0.0, 0.5]), "slows down to land on a goal 5 cm away"


def test_spawn_is_separated_and_avoids_given_points():
    rng = np.random.default_rng(0)
    avoid = np.array([[0.0, 0.0]])
    p = sample_separated(rng, 150, 10.0, 0.6, avoid=avoid, avoid_sep=1.5)
    d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(150) * 1e9
    assert d.min() >= 0.6
    assert np.linalg.norm(p, axis=1).min() >= 1.5
    assert np.all(np.abs(p) <= 10.0)


def test_too_many_pedestrians_for_the_arena_is_a_clear_error():
    env = NavigationEnv(NavConfig(n_pedestrians=200, arena_half_size=3.0))
    with pytest.raises(ValueError, match="enlarge arena_half_size or use fewer pedestrians"):
        env.reset(seed=0)


def test_pedestrians_can_be_made_to_see_the_robot():
    # a pedestrian walking straight at a standing car: with sees_robot it steers around
    results = {}
    for sees in (False, True):
        cfg = NavConfig(n_pedestrians=1, crowd=CrowdConfig(speed_range=(1.0, 1.0), sees_robot=True
                                                           if sees else False))
        env = NavigationEnv(cfg)
        env.reset_to(np.zeros(2), 0.0, np.array([4.0, 4.0]), np.array([[3.0, 0.0]]),
                     np.random.default_rng(0))
        env.crowd.goal[:] = [[-3.0, 0.0]]
        hit = False
        for _ in range(60):
            _, info = env.step([0.0, 0.0])
            env.crowd.goal[:] = [[-3.0, 0.0]]
            hit |= info.collision
        results[sees] = hit
    assert results == {False: True, True: False}
