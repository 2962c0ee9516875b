"""Baselines (G-PFM, S-MPC), the privileged planner, and the model-free check."""
import numpy as np
import pytest
import torch

from conftest import place, standing_crowd
from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.controllers import controller_names, make_controller
from sncbf_mj.evaluation.episodes import run_episode
from sncbf_mj.controllers.privileged_planner import PlannerConfig
from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

CKPT = REPO_DIR / "checkpoints"


def drive(env, ctrl, obs, steps=150):
    ctrl.reset(obs.ego)
    hit, goal = False, False
    for _ in range(steps):
        obs, info = env.step(ctrl.decide(obs).action)
        hit |= info.collision
        if info.goal_reached:
            goal = True
            break
    return hit, goal, obs


@pytest.mark.parametrize("robot", ["single_integrator", "double_integrator", "dubins"])
def test_gpfm_steers_around_a_standing_pedestrian_with_analytic_kinematics(robot):
    env = NavigationEnv(NavConfig(robot=robot, n_pedestrians=1, crowd=standing_crowd()))
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.3)])
    hit, goal, _ = drive(env, make_controller("gpfm", env), obs)
    assert goal and not hit


def test_gpfm_needs_the_analytic_kinematics(monkeypatch):
    from sncbf_mj.robots import kinematics
    monkeypatch.setattr(kinematics, "velocity_to_action", _refuse)
    env = NavigationEnv(NavConfig(n_pedestrians=1))
    obs = env.reset(seed=0)
    with pytest.raises(AssertionError, match="analytic"):
        make_controller("gpfm", env).decide(obs)


def _refuse(*a, **k):
    raise AssertionError("analytic kinematics called")


def smpc(env, depth, branching, seed=0):
    return make_controller("smpc", env, torch.Generator().manual_seed(seed),
                           dynamics=str(CKPT / "dynamics_car.pt"), depth=depth, branching=branching)


def test_smpc_scores_exactly_the_branches_of_its_tree():
    env = NavigationEnv(NavConfig(n_pedestrians=2))
    obs = env.reset(seed=0)
    for depth, b in ((1, 8), (2, 8), (2, 16), (3, 8)):
        ctrl = smpc(env, depth, b)
        ctrl.reset(obs.ego)
        d = ctrl.decide(obs)
        assert ctrl.level_sizes == [b ** k for k in range(1, depth + 1)]
        assert d.action.shape == (2,) and np.all(np.isfinite(d.action))
        assert np.all(d.action >= env.robot.action_low) and np.all(d.action <= env.robot.action_high)


def walker_scene():
    """A pedestrian 3 m ahead of a car moving at 1 m/s, walking straight at it at 1.2 m/s."""
    crowd = CrowdConfig(speed_range=(1.2, 1.2))
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=crowd, time_limit=6.0))
    obs = place(env, start=(-1.5, 0.0), goal=(3.5, 0.0), peds=[(1.5, 0.0)])
    env.crowd.goal[:] = [[-4.5, 0.0]]  # straight down the car's line
    for _ in range(5):  # get the car moving; the pedestrian starts walking
        obs, info = env.step([1.0, 0.0])
        env.crowd.goal[:] = [[-4.5, 0.0]]
    return env, obs


def test_smpc_avoids_the_predicted_position_of_a_head_on_walker():
    env, obs = walker_scene()
    ctrl = smpc(env, depth=2, branching=16)
    hit = False
    for _ in range(25):
        obs, info = env.step(ctrl.decide(obs).action)
        env.crowd.goal[:] = [[-4.5, 0.0]]
        hit |= info.collision
    assert not hit


def test_the_privileged_planner_avoids_a_pedestrian_walking_at_a_moving_car():
    env, obs = walker_scene()
    nominal_env, nominal_obs = walker_scene()
    nominal = make_controller("nominal", nominal_env)
    hits = {"planner": False, "nominal": False}
    planner = make_controller("privileged_planner", env)
    for _ in range(30):
        obs, info = env.step(planner.decide(obs).action)
        env.crowd.goal[:] = [[-4.5, 0.0]]
        hits["planner"] |= info.collision
        nominal_obs, ninfo = nominal_env.step(nominal.decide(nominal_obs).action)
        nominal_env.crowd.goal[:] = [[-4.5, 0.0]]
        hits["nominal"] |= ninfo.collision
    assert hits == {"planner": False, "nominal": True}, hits


def test_the_planner_leaves_the_world_as_it_found_it_and_is_deterministic():
    env = NavigationEnv(NavConfig(n_pedestrians=6))
    obs = env.reset(seed=3)
    before = env.get_world_state()
    planner = make_controller("privileged_planner", env, grid=3, horizon=4)
    a1 = planner.decide(obs).action
    after = env.get_world_state()
    assert np.array_equal(before.physics, after.physics) and np.array_equal(before.history, after.history)
    assert np.array_equal(a1, planner.decide(obs).action)


def test_reusing_the_nominal_rollout_changes_no_decision():
    """The planner that extends its last nominal rollout by one period decides exactly as
    the one that re-simulates it, through steps with and without a library search."""
    envs = [NavigationEnv(NavConfig(n_pedestrians=6, arena_half_size=2.5)) for _ in range(2)]
    obs = [e.reset(seed=SEARCH_SEED) for e in envs]
    planners = [make_controller("privileged_planner", e, grid=3, horizon=8, reuse_nominal=r)
                for e, r in zip(envs, (True, False))]
    for _ in range(40):
        acts = [p.decide(o).action for p, o in zip(planners, obs)]
        assert np.array_equal(acts[0], acts[1])
        steps = [e.step(a) for e, a in zip(envs, acts)]
        obs = [s[0] for s in steps]
        assert np.array_equal(obs[0].ego, obs[1].ego)
        if steps[0][1].goal_reached or steps[0][1].collision:
            break
    assert planners[0].reused > 10 and planners[1].reused == 0
    assert planners[0].searches == planners[1].searches > 0


SEARCH_SEED = 3
"""A scene whose nominal plan meets a pedestrian within the first 40 steps."""


MODEL_FREE_SETTINGS = {
    "sncbf": {"dynamics": str(CKPT / "dynamics_car.pt"), "barrier": str(CKPT / "sncbf_car_p2.pt")},
    "spfm": {"dynamics": str(CKPT / "dynamics_car.pt")},
    "smpc": {"dynamics": str(CKPT / "dynamics_car.pt"), "depth": 2, "branching": 8},
    "privileged_planner": {"grid": 3, "horizon": 5},
}


@pytest.mark.parametrize("name", [n for n in controller_names("continuous") if n != "gpfm"])
def test_every_controller_but_gpfm_completes_an_episode_without_analytic_models(name, monkeypatch,
                                                                              request):
    from sncbf_mj.robots import kinematics
    monkeypatch.setattr(kinematics, "velocity_to_action", _refuse)
    robot = "holonomic" if name == "orca_robot" else "car"  # ORCA commands a velocity
    env = NavigationEnv(NavConfig(robot=robot, n_pedestrians=3, time_limit=3.0))
    settings = dict(MODEL_FREE_SETTINGS.get(name, {}))
    if name in ("ppo", "sncbf_ppo"):
        settings["policy"] = request.getfixturevalue("tiny_ppo_car")
    if name == "sncbf_ppo":
        settings.update(MODEL_FREE_SETTINGS["sncbf"])
    result = run_episode(env, make_controller(name, env, **settings), 5)
    assert result.steps >= 1 and result.outcome in ("goal", "collision", "control_failure", "timeout")


def test_failure_analysis_finds_when_a_nominal_collision_became_certain():
    from sncbf_mj.evaluation.failures import analyse_failures, replay_worlds
    from sncbf_mj.evaluation.runner import evaluate
    from sncbf_mj.evaluation.specs import ControllerSpec, EvalProtocol, ScenarioSpec
    scenario, nominal = ScenarioSpec(pedestrians=6, time_limit=10.0), ControllerSpec("nominal")
    rows = evaluate(scenario, [nominal], EvalProtocol(seeds=(0,), episodes_per_seed=4, workers=1),
                    progress=False)
    failed = [r for r in rows if not r["success"]]
    assert failed, "the nominal controller collides in some of these episodes"
    _, worlds, outcome = replay_worlds(scenario, nominal, 0, failed[0]["episode"])
    assert outcome == failed[0]["outcome"] and len(worlds) == failed[0]["steps"], "replays exactly"
    an = analyse_failures(scenario, nominal, rows, PlannerConfig(grid=4, horizon=10))
    assert an["failures"] == len(failed) == an["let_in"] + an["trapped_from_start"]
    assert an["let_in"] >= 1, "a controller that ignores pedestrians walks into avoidable contacts"
    for f in an["episodes"]:
        if f["last_escapable_step"] is not None:
            assert 0 <= f["steps_before_end"] < f["steps"]


def test_lead_in_plans_hold_their_action_then_hand_over_to_the_goal_seeker():
    """lead_in k doubles the library: the constant plans, then the same actions held for
    k periods and followed by the goal-seeker. Held 0 periods a plan is the nominal one;
    held the whole horizon it is the constant one; in between it is neither."""
    from sncbf_mj.controllers.privileged_planner import PrivilegedPlanner
    env = NavigationEnv(NavConfig(n_pedestrians=0))
    env.reset(seed=0)
    planner = PrivilegedPlanner(env, PlannerConfig(grid=3, horizon=8, lead_in=3))
    assert len(planner.plans) == 18
    assert (planner.holds[:9] == 8).all() and (planner.holds[9:] == 3).all()
    assert np.array_equal(planner.plans[:9], planner.plans[9:])
    turn = planner.plans[0]  # full reverse, full steer: away from the goal
    nominal, held0, held3, constant, held8 = planner.evaluate(
        [(None, None), (turn, 0), (turn, 3), (turn, None), (turn, 8)])
    assert nominal == held0 and constant == held8
    assert held3.final_distance not in (nominal.final_distance, constant.final_distance)
    with pytest.raises(ValueError, match="lead_in"):
        PlannerConfig(horizon=5, lead_in=6)
