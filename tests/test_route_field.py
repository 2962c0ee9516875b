"""The route field (controllers.route_field) and SN-CBF's ranking with it, on MuJoCo."""
import numpy as np
import pytest
import torch

from conftest import place, standing_crowd
from test_controller import DYNAMICS, BrakingBarrier
from sncbf_mj.controllers.route_field import RouteField, RouteFieldConfig
from sncbf_mj.controllers.planner import PlannerConfig
from sncbf_mj.controllers.sncbf import SNCBFConfig, SNCBFController
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

WALL = [(0.0, y) for y in np.arange(-3.0, 1.6, 0.65)]
"""Standing obstacles 0.65 m apart (5 cm gaps) across x = 0 from y = -3 to 1.55: the way
past is above them."""


def built(centres, velocities=None, lookahead=0.0, robot=(-3.0, 0.0), goal=(3.0, 0.0)):
    centres = np.asarray(centres, float).reshape(-1, 2)
    velocities = np.zeros_like(centres) if velocities is None else np.asarray(velocities, float)
    field = RouteField(RouteFieldConfig(resolution=0.1, lookahead=lookahead))
    field.build(np.array(robot), np.array(goal), centres, velocities, clearance=0.6)
    return field


def test_free_space_adds_nothing():
    field = built(np.zeros((0, 2)))
    points = torch.tensor([[-3.0, 0.0], [0.0, 2.0], [2.5, -1.2], [-5.0, 4.0]])
    assert torch.all(field.excess(points).abs() < 1e-9)


def test_a_wall_prices_the_way_round_its_open_end():
    field = built(WALL)
    goal = torch.tensor([3.0, 0.0])
    behind, above = torch.tensor([[-1.0, -1.0]]), torch.tensor([[-1.0, 2.5]])
    cost = lambda p: float(torch.linalg.norm(p - goal) + field.excess(p))
    assert float(field.excess(behind)) > 2.0  # the way round is over 2 m longer
    assert cost(above) < cost(behind)  # toward the open end is cheaper
    # on the goal's side nothing is in the way
    assert float(field.excess(torch.tensor([[1.0, -1.0]]))) < 0.2


def test_only_obstacles_within_the_sensing_radius_are_priced():
    """The wall is 3 m from the robot: with a 2 m sensing radius nothing is priced; with
    4 m it is, as with no radius."""
    field = lambda r: RouteField(RouteFieldConfig(resolution=0.1, sensing_radius=r))
    behind = torch.tensor([[-1.0, -1.0]])
    excess = {}
    for r in (0.0, 2.0, 4.0):
        f = field(r)
        f.build(np.array([-3.0, 0.0]), np.array([3.0, 0.0]), np.array(WALL), np.zeros((len(WALL), 2)),
                clearance=0.6)
        excess[r] = float(f.excess(behind))
    assert excess[2.0] < 1e-9 and excess[4.0] > 0.5 and excess[0.0] >= excess[4.0] - 1e-9
    with pytest.raises(ValueError, match="RouteFieldConfig.sensing_radius"):
        RouteFieldConfig(sensing_radius=-1.0)


def test_lookahead_prices_where_a_walking_obstacle_is_heading():
    walker = [(0.0, -2.0)]
    toward_route = [(0.0, 1.0)]  # it will be on the straight route in 2 s
    still, ahead = built(walker), built(walker, toward_route, lookahead=2.0)
    point = torch.tensor([[-1.0, 0.0]])
    assert float(still.excess(point)) < 0.05
    assert float(ahead.excess(point)) > float(still.excess(point)) + 0.1


def test_route_field_settings_are_checked():
    with pytest.raises(ValueError, match="RouteFieldConfig.resolution"):
        RouteFieldConfig(resolution=-0.1)
    with pytest.raises(ValueError, match="RouteFieldConfig.crowd_cost"):
        RouteFieldConfig(resolution=0.1, crowd_cost=-1.0)
    with pytest.raises(ValueError, match="before build"):
        RouteField().excess(torch.zeros(1, 2))


def drive(route_resolution: float, seed: int = 0, steps: int = 220):
    """SN-CBF past WALL; route_resolution [m] of the route field, 0: without one."""
    env = NavigationEnv(NavConfig(n_pedestrians=len(WALL), crowd=standing_crowd(),
                                  time_limit=30.0))
    obs = place(env, start=(-3.0, -0.5), goal=(3.0, -0.5), peds=WALL, seed=seed)
    ctrl = SNCBFController(env.robot, DYNAMICS, BrakingBarrier(),
                           SNCBFConfig(planner=PlannerConfig(route=RouteFieldConfig(
                               resolution=route_resolution, margin=3.0) if route_resolution else None)),
                           torch.Generator().manual_seed(seed), control_dt=env.config.control_dt)
    ctrl.reset(obs.ego)
    for _ in range(steps):
        obs, info = env.step(ctrl.decide(obs).action)
        assert not info.collision
        if info.goal_reached:
            return True
    return False


def test_the_car_finds_the_way_round_a_wall_only_with_the_route_field():
    """A wall of standing pedestrians across the straight route (its open end 2 m to one
    side): the paper's nearest-goal ranking stops the car in front of it; with the route
    field the car drives round and reaches the goal, without a contact either way."""
    assert drive(0.1), "with the route field the car reaches the goal"
    assert not drive(0.0, steps=120), "without it the car stays behind the wall"


def test_the_field_is_dijkstra_over_the_whole_8_connected_grid():
    """The cached graph structure gives the same field as a graph built edge by edge."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import dijkstra
    from sncbf_mj.controllers.route_field import octile
    rng = np.random.default_rng(1)
    centres, velocities = rng.uniform(-2, 2, (6, 2)), rng.uniform(-1, 1, (6, 2))
    robot, goal = np.array([0.2, -2.0]), np.array([-0.1, 2.0])
    field = RouteField(RouteFieldConfig(resolution=0.25, margin=1.0, lookahead=1.0))
    field.build(robot, goal, centres, velocities, clearance=0.6)
    field.build(robot, goal, centres, velocities, clearance=0.6)  # the cached structure
    c = field.config
    lo = np.minimum(robot, goal) - c.margin
    n = np.ceil((np.maximum(robot, goal) + c.margin - lo) / c.resolution).astype(int) + 1
    xs, ys = lo[0] + c.resolution * np.arange(n[0]), lo[1] + c.resolution * np.arange(n[1])
    price = 1.0 + field.prices(xs, ys, centres, velocities, 0.6)
    rows, cols, w = [], [], []
    for i in range(n[0]):
        for j in range(n[1]):
            for di in (-1, 0, 1):
                for dj in (-1, 0, 1):
                    if (di or dj) and 0 <= i + di < n[0] and 0 <= j + dj < n[1]:
                        rows.append(i * n[1] + j)
                        cols.append((i + di) * n[1] + j + dj)
                        w.append(0.5 * (price[i, j] + price[i + di, j + dj]) * np.hypot(di, dj)
                                 * c.resolution)
    graph = coo_matrix((w, (rows, cols)), shape=(n[0] * n[1],) * 2).tocsr()
    gi, gj = int(round((goal[0] - lo[0]) / c.resolution)), int(round((goal[1] - lo[1]) / c.resolution))
    to_goal = dijkstra(graph, indices=gi * n[1] + gj).reshape(n)
    expected = np.maximum(to_goal - octile(xs[:, None] - xs[gi], ys[None] - ys[gj]), 0.0)
    np.testing.assert_allclose(field.excess_grid, expected, atol=1e-9)
