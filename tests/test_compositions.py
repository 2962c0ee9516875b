"""SN-CBF as a barrier filter over a nominal: what the filter admits, the filter off, and
compositions that build from their settings alone and survive a round trip."""
import dataclasses
import json

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import place, standing_crowd
from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.controllers import make_controller
from sncbf_mj.controllers.barrier_filter import BarrierFilter, FilterConfig
from sncbf_mj.controllers.base import sample_candidates
from sncbf_mj.controllers.compositions import (COMPOSITIONS, DEPLOYED, PAPER, config_from_dict,
                                               non_default, over_goal_ranking, planner_alone,
                                               with_overrides)
from sncbf_mj.controllers.nominal import GoalSeekingController, NominalController
from sncbf_mj.controllers.planner import PlannerConfig
from sncbf_mj.controllers.route_field import RouteFieldConfig
from sncbf_mj.evaluation.episodes import run_episode
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
from sncbf_mj.evaluation.sweep import SweepJob
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from test_controller import DYNAMICS, BrakingBarrier, DistanceBarrier

CAR_DYNAMICS = str(REPO_DIR / "checkpoints" / "dynamics_car.pt")
CAR_BARRIER = str(REPO_DIR / "checkpoints" / "sncbf_car_p2.pt")
ENV = NavigationEnv(NavConfig(n_pedestrians=3, crowd=standing_crowd()))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(st.tuples(st.floats(-1.5, 1.5), st.floats(-1.5, 1.5)), min_size=3, max_size=3),
       st.floats(0.0, 1.6), st.sampled_from(["paper", "margin", "cbf"]),
       st.sampled_from([0.0, 0.3]), st.sampled_from(["fail", "brake", "escape"]),
       st.integers(0, 2 ** 16), st.floats(-0.3, 0.3))
def test_the_filter_never_admits_a_candidate_with_b_at_most_zero_while_one_has_b_above(
        peds, speed, tier, viability, fallback, seed, offset):
    obs = place(ENV, start=(0.0, 0.0), goal=(3.0, 0.0), peds=peds)
    obs.ego[3] = speed  # moving forward: some candidates cannot stop in time
    filt = BarrierFilter(ENV.robot, DYNAMICS, BrakingBarrier(margin=0.1, offset=offset),
                         FilterConfig(tier=tier, margin=0.4, viability_horizon=viability,
                                      fallback=fallback), ENV.config.control_dt)
    gen = torch.Generator().manual_seed(seed)
    actions = sample_candidates(ENV.robot, 48, np.array([1.0, 0.0]), obs.ego, gen)
    adm = filt.admit(obs, actions, gen)
    feasible = adm.barrier > 0
    assert not bool((adm.admitted & ~feasible).any()), "an admitted candidate has B <= 0"
    if feasible.any():
        assert adm.admitted.any() and adm.fallback is None and not adm.failed
    else:
        assert adm.fallback is not None and adm.failed == (fallback == "fail")


def test_the_filter_off_over_the_goal_seeker_is_exactly_the_goal_seeker():
    """planner_alone(...) with nominal="goal_seeker": every candidate admitted, the
    goal-seeker's proposal applied unchanged, so the episode is the nominal's own."""
    env = NavigationEnv(NavConfig(n_pedestrians=6))
    seeker = GoalSeekingController(env.robot)
    for seed in (0, 1):
        obs = env.reset(seed=seed)
        ctrl = make_controller("sncbf", env, torch.Generator().manual_seed(seed),
                               dynamics=CAR_DYNAMICS, config=planner_alone(PAPER),
                               nominal="goal_seeker")
        assert ctrl.barrier is None  # nothing was loaded: the barrier plays no part
        ctrl.reset(obs.ego)
        for _ in range(30):
            d = ctrl.decide(obs)
            np.testing.assert_array_equal(d.action, seeker(obs.ego, obs.goal))
            obs, info = env.step(d.action)
            if info.collision or info.goal_reached:
                break
    filtered = run_episode(env, make_controller("sncbf", env, torch.Generator().manual_seed(0),
                                                dynamics=CAR_DYNAMICS, config=planner_alone(PAPER),
                                                nominal="goal_seeker"), 3)
    plain = run_episode(env, NominalController(seeker), 3)
    assert (filtered.outcome, filtered.steps) == (plain.outcome, plain.steps)


def test_the_filter_over_the_goal_seeker_keeps_to_it_only_where_it_is_admitted():
    """A pedestrian standing on the goal-seeker's line: it drives into it alone; with the
    filter on it never collides, and applies the proposal whenever that is admitted."""
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd(), time_limit=8.0))
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.0)])
    ctrl = make_controller("sncbf", env, torch.Generator().manual_seed(0), dynamics=DYNAMICS,
                           barrier=BrakingBarrier(margin=0.2), config=PAPER, nominal="goal_seeker")
    seeker = GoalSeekingController(env.robot)
    ctrl.reset(obs.ego)
    kept = 0
    for _ in range(60):
        d = ctrl.decide(obs)
        kept += bool(np.array_equal(d.action, seeker(obs.ego, obs.goal)))
        obs, info = env.step(d.action)
        assert not info.collision
    assert kept >= 5, "far from the pedestrian the proposal is admitted and applied"


ROUTED = with_overrides(DEPLOYED, {"planner": {"route": {"resolution": 0.2, "margin": 4.0}}})
CASES = {**COMPOSITIONS, "planner_alone": planner_alone(DEPLOYED),
         "over_goal_ranking": over_goal_ranking(DEPLOYED), "routed": ROUTED}


@pytest.mark.parametrize("name", sorted(CASES))
def test_each_composition_builds_from_its_settings_alone_and_round_trips(name):
    config = CASES[name]
    stored = json.loads(json.dumps(non_default(config)))  # as a summary.json holds it
    assert config_from_dict(stored) == config
    env = NavigationEnv(NavConfig(n_pedestrians=2))
    for given in (config, stored):
        ctrl = ControllerSpec("sncbf", {"dynamics": CAR_DYNAMICS, "barrier": CAR_BARRIER,
                                        "config": given}).build(env, 0)
        assert ctrl.config == config
        obs = env.reset(seed=0)
        ctrl.reset(obs.ego)
        assert np.all(np.isfinite(ctrl.decide(obs).action))
    job = SweepJob(ScenarioSpec("car", 2), ControllerSpec("sncbf", {"config": config}), 0, 1)
    same = SweepJob(ScenarioSpec("car", 2), ControllerSpec("sncbf", {"config": config_from_dict(stored)}), 0, 1)
    assert job.key() == same.key()
    others = {SweepJob(ScenarioSpec("car", 2), ControllerSpec("sncbf", {"config": c}), 0, 1).key()
              for n, c in CASES.items() if c != config}
    assert job.key() not in others


def test_overrides_name_the_settings_that_exist():
    assert with_overrides(PAPER, {"filter": {"tier": "margin"}}).filter.tier == "margin"
    with pytest.raises(ValueError, match=r"SNCBFConfig.filter has no setting 'teir'; it has \["):
        with_overrides(PAPER, {"filter": {"teir": "margin"}})
    with pytest.raises(ValueError, match="tier must be one of"):
        with_overrides(PAPER, {"filter": {"tier": "bold"}})
    with pytest.raises(ValueError, match="composition 'bold': not an SN-CBF composition"):
        make_controller("sncbf", ENV, dynamics=CAR_DYNAMICS, barrier=CAR_BARRIER, config="bold")
    route = with_overrides(PAPER, {"planner": {"route": {"resolution": 0.3}}}).planner.route
    assert route == RouteFieldConfig(resolution=0.3)
    assert non_default(PlannerConfig()) == {}
    assert dataclasses.replace(DEPLOYED, candidates=64) != DEPLOYED


def test_the_barrier_sets_invariance_is_counted_for_filters_and_only_for_them():
    from sncbf_mj.evaluation.episodes import summarise
    ckpt = REPO_DIR / "checkpoints"
    env = NavigationEnv(NavConfig(robot="car", n_pedestrians=6, arena_half_size=4.0,
                                  time_limit=6.0))
    results = {}
    for name, settings in (("paper", {"config": "paper"}), ("nominal", None)):
        out = []
        for seed in (1_000_001, 1_000_002):  # a collision and a goal in the twin's episodes
            ctrl = (make_controller("sncbf", env, torch.Generator().manual_seed(seed),
                                    dynamics=str(ckpt / "dynamics_car.pt"),
                                    barrier=str(ckpt / "sncbf_car_p2.pt"), **settings)
                    if settings else make_controller("nominal", env))
            out.append(run_episode(env, ctrl, seed))
        results[name] = out
    for r in results["paper"]:
        assert r.barrier_decisions == r.steps  # one per decision
        assert r.kept_positive <= r.positive_states < r.barrier_decisions  # not the first
        # a control failure is an empty feasible set: it is counted
        assert r.outcome != "control_failure" or r.empty_feasible >= 1
    s = summarise(results["paper"])
    assert 0.0 <= s["forward_invariance"] <= 1.0
    assert all(r.barrier_decisions == 0 for r in results["nominal"])
    n = summarise(results["nominal"])
    assert np.isnan(n["forward_invariance"]) and np.isnan(n["empty_per_100"])
