"""The SN-CBF ranking's look-ahead (controllers.anticipation): held actions, goal-approach
plans, arrival costs and path clearances, and the car's approach to a goal inside its
turning circle on real MuJoCo episodes."""
import numpy as np
import pytest
import torch

from conftest import place, standing_crowd
from test_controller import DYNAMICS, DistanceBarrier
from sncbf_mj.controllers.anticipation import (approach_plans, arrival, held_positions,
                                               path_clearance, second_actions, within_reach)
from sncbf_mj.controllers.planner import (ApproachConfig, PlannerConfig, RepulsionConfig,
                                          planned_rows)
from sncbf_mj.controllers.sncbf import SNCBFConfig, SNCBFController
from sncbf_mj.robots.registry import make_robot
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv


def test_path_clearance_takes_each_segments_closest_approach():
    """A path (0,0) -> (1,0) -> (2,0), one period each, passes a standing obstacle at
    (1, 1) at 1 m (between samples for one at (0.5, 1)); with only the first point
    counted (until 0) the distance is from (0, 0); a walker's position moves with time."""
    path = torch.tensor([[[0.0, 0.0], [1.0, 0.0], [2.0, 0.0]]])
    obstacles = torch.tensor([[1.0, 1.0], [0.5, 1.0]])
    still = torch.zeros(2, 2)
    d = path_clearance(path, obstacles, still, dt=1.0)
    assert d.shape == (1, 2)
    assert torch.allclose(d, torch.tensor([[1.0, 1.0]]), atol=1e-6)
    first = path_clearance(path, obstacles, still, dt=1.0, until=torch.tensor([0]))
    assert torch.allclose(first, torch.tensor([[2.0 ** 0.5, 1.25 ** 0.5]]), atol=1e-6)
    # a walker from (2, 1) at (-1, 0) m/s sits at (1, 1) after one period, above (1, 0)
    walker = path_clearance(path, torch.tensor([[2.0, 1.0]]), torch.tensor([[-1.0, 0.0]]), dt=1.0)
    assert torch.allclose(walker, torch.tensor([[1.0]]), atol=1e-6)


def test_within_reach_never_drops_an_obstacle_that_comes_that_close():
    """On random paths and walking crowds, every obstacle whose path clearance is under
    the reach is kept, and some far ones are dropped (the cut is a bound, and it cuts)."""
    gen = torch.Generator().manual_seed(0)
    for _ in range(50):
        steps = 0.2 * torch.randn(16, 10, 2, generator=gen)
        path = torch.randn(1, 1, 2, generator=gen) + torch.cumsum(steps, dim=1)
        centres = 6.0 * torch.randn(200, 2, generator=gen)
        walking = 1.5 * torch.randn(200, 2, generator=gen)
        near = within_reach(path, centres, walking, dt=0.1, reach=1.1)
        d = path_clearance(path, centres, walking, dt=0.1).min(dim=0).values
        assert near[d < 1.1].all()
        assert (~near).any()


def test_planned_rows_keep_the_previous_and_stop_actions_within_the_limit():
    """Candidates are 126 random ones, then the previous and the stop action: with a
    limit, those two (when feasible) and the first feasible random ones get plans."""
    feasible = torch.ones(128, dtype=torch.bool)
    feasible[:126:3] = False
    rows = planned_rows(feasible, 32)
    random_feasible = torch.nonzero(feasible[:126]).flatten()
    assert rows.tolist() == random_feasible[:30].tolist() + [126, 127]
    assert torch.equal(planned_rows(feasible, 0), torch.nonzero(feasible).flatten())
    few = torch.zeros(128, dtype=torch.bool)
    few[[3, 127]] = True
    assert planned_rows(few, 32).tolist() == [3, 127]


def test_approach_plans_share_the_held_segment_and_branch_after_it():
    """(l, 10, H, 2): nine second actions plus the candidate held on; the first `hold`
    positions are the held rollout's for every branch, the last branch is the held
    rollout throughout."""
    car = make_robot("car")
    torch.manual_seed(0)
    state = torch.tensor([0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    actions = torch.tensor([[1.5, 0.3], [-0.5, -0.2], [0.0, 0.0]])
    with torch.no_grad():
        nxt = DYNAMICS.predict(state, actions)
    second = second_actions(car)
    assert second.shape == (9, 2)
    assert torch.equal(second.min(0).values, torch.as_tensor(car.action_low, dtype=torch.float32))
    plans = approach_plans(DYNAMICS, nxt, actions, second, hold=4, periods=12)
    assert plans.shape == (3, 10, 12, 2)
    held = held_positions(DYNAMICS, nxt, actions, 11)  # x' and 11 more
    assert torch.allclose(plans[:, :, :4], held[:, None, :4].expand(3, 10, 4, 2), atol=1e-6)
    assert torch.allclose(plans[:, -1], held, atol=1e-5)
    assert not torch.allclose(plans[:, 0, -1], plans[:, -1, -1])


def test_arrival_prefers_the_sooner_close_approach():
    """Two plans: one reaches 0.05 m of the goal at t = 4 dt, one 0.15 m at t = 1 dt. With a
    price of 0.5 m/s (dt 0.1 s) the second is cheaper (0.15 + 0.05 < 0.05 + 0.2); with no
    price the first."""
    goal = torch.zeros(2)
    far = torch.tensor([1.0, 0.0])
    a = torch.stack([far, far * 0.5, far * 0.2, far * 0.05])  # 0.05 m at index 3
    b = torch.stack([far * 0.15, far * 0.6, far, far])       # 0.15 m at index 0
    plans = torch.stack([a, b])[None]  # (1, 2, 4, 2)
    cost, best, when = arrival(plans, goal, price=0.5, dt=0.1)
    assert torch.allclose(cost, torch.tensor([0.15 + 0.05]))
    assert int(when[0]) == 0 and torch.equal(best[0], b)
    cost0, best0, when0 = arrival(plans, goal, price=0.0, dt=0.1)
    assert torch.allclose(cost0, torch.tensor([0.05])) and int(when0[0]) == 3


@pytest.mark.parametrize("goal", [(0.2, 0.7), (0.4, 0.6)])
def test_goal_approach_gets_a_car_to_a_goal_inside_its_turning_circle_sooner(goal):
    """A car at rest, its goal 0.73 m to its left, inside its 0.78 m turning circle (empty
    room): ranked by the approach plans' arrival cost it gets there in at most 30 periods
    with every sampling seed, and sooner on average than the one-step nearest-goal rule."""
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd(), time_limit=10.0))
    steps = {}
    for radius in (0.0, 1.0):
        steps[radius] = []
        for seed in range(3):
            obs = place(env, start=(0.0, 0.0), goal=goal, peds=[(3.0, 3.0)])
            ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(),
                                   SNCBFConfig(64, planner=PlannerConfig(
                                       approach=ApproachConfig(radius=radius))),
                                   torch.Generator().manual_seed(seed),
                                   control_dt=env.config.control_dt)
            ctrl.reset(obs.ego)
            for k in range(80):
                obs, info = env.step(ctrl.decide(obs).action)
                assert not info.collision
                if info.goal_reached:
                    break
            assert info.goal_reached, f"radius {radius}, seed {seed}: goal not reached in 8 s"
            steps[radius].append(k + 1)
    assert max(steps[1.0]) <= 30, steps
    assert np.mean(steps[1.0]) < np.mean(steps[0.0]), steps


def test_goal_approach_settings_are_checked():
    with pytest.raises(ValueError, match="ApproachConfig.horizon"):
        ApproachConfig(radius=1.0, hold=1.0, horizon=0.5)
    with pytest.raises(ValueError, match="ApproachConfig.radius"):
        ApproachConfig(radius=-1.0)
    with pytest.raises(ValueError, match="held_action needs horizon"):
        RepulsionConfig(eta=0.05, held_action=True)
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd()))
    with pytest.raises(ValueError, match="control_dt"):
        SNCBFController(env.robot, DYNAMICS, DistanceBarrier(),
                        SNCBFConfig(32, planner=PlannerConfig(approach=ApproachConfig(radius=1.0))))


def test_held_action_repulsion_tells_a_turn_toward_a_pedestrian_from_a_turn_away():
    """A car at rest, a pedestrian standing 1 m ahead and 0.6 m to the left. One period on,
    a full-left and a full-right candidate are still about where the car is, so the
    one-step-velocity repulsion barely tells them apart; held for 1 s through the learned
    dynamics, the left turn drives at the pedestrian and is repelled far more."""
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd()))
    obs = place(env, start=(0.0, 0.0), goal=(3.0, 0.0), peds=[(1.0, 0.6)])
    actions = torch.tensor([[1.5, 0.4], [1.5, -0.4]])
    with torch.no_grad():
        nxt = DYNAMICS.predict(torch.as_tensor(obs.ego, dtype=torch.float32), actions)
    last = np.array([[1.0, 0.6, 0.0, 0.0]])
    terms = {}
    for held in (False, True):
        ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(),
                               SNCBFConfig(32, planner=PlannerConfig(repulsion=RepulsionConfig(
                                   eta=0.05, horizon=1.0, held_action=held))),
                               control_dt=env.config.control_dt)
        terms[held] = ctrl.nominal.repulsion_term(obs.ego, nxt, last, actions=actions).numpy()
    left, right = terms[True]
    assert left > right + 0.05, terms
    assert left - right > 5 * abs(terms[False][0] - terms[False][1]), terms
