"""Walls: MuJoCo contacts like any obstacle, ORCA keeps pedestrians off them, and
controllers see them as static obstacles."""
import numpy as np

from conftest import place, standing_crowd
from sncbf_mj.controllers import make_controller
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv


def room(n=6, **kw):
    return NavigationEnv(NavConfig(n_pedestrians=n, arena_half_size=4.0, walls=True, **kw))


def test_driving_into_a_wall_is_a_collision_with_that_wall():
    env = room(n=1, crowd=standing_crowd())
    place(env, start=(2.0, 0.0), yaw=0.0, goal=(-2.0, 0.0), peds=[(-3.0, 3.0)])
    for _ in range(40):
        obs, info = env.step([1.5, 0.0])
        if info.collision:
            break
    assert info.collision and info.colliders == (1,), "obstacle 1 = the first wall (east)"
    assert obs.ego[0] > 3.4 and info.clearance <= 1e-3


def test_walls_appear_as_static_obstacles_at_the_nearest_wall_point():
    env = room(n=2)
    obs = place(env, start=(1.0, -2.5), goal=(-2.0, 0.0), peds=[(-3.0, 3.0), (3.0, 3.0)])
    walls = obs.obstacles_world[2:]
    assert walls.shape == (4, 8, 4) and np.all(walls[:, :, 2:] == 0)
    r = env.config.crowd.radius
    assert np.allclose(walls[:, -1, :2], [[4 + r, -2.5], [-4 - r, -2.5], [1.0, 4 + r], [1.0, -4 - r]])
    # the distance to each wall disc is the distance to the wall face
    south = np.linalg.norm(walls[3, -1, :2] - obs.ego[:2]) - r
    assert abs(south - 1.5) < 1e-9


def test_orca_keeps_pedestrians_inside_the_room():
    env = room(n=12)
    env.reset(seed=1)
    worst = 0.0
    for _ in range(300):
        obs, _ = env.step(env.robot.stop_action(env.observation().ego))
        worst = max(worst, float(np.max(np.abs(obs.obstacles_world[:12, -1, :2]))))
    assert worst < 4.0, f"a pedestrian's centre reached {worst:.2f} m: through the wall"


def test_spfm_drives_along_a_wall_to_a_goal_beside_it_without_touching_it():
    env = room(n=1, crowd=standing_crowd())
    obs = place(env, start=(-3.0, 3.3), yaw=0.0, goal=(3.0, 3.3), peds=[(-3.0, -3.0)])
    ctrl = make_controller("spfm", env, dynamics="checkpoints/dynamics_car.pt")
    goal, clearance = False, np.inf
    for _ in range(80):
        obs, info = env.step(ctrl.decide(obs).action)
        assert not info.collision
        clearance = min(clearance, info.clearance)
        if info.goal_reached:
            goal = True
            break
    assert goal and clearance > 0.05
