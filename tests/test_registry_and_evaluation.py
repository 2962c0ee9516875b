"""The controller registry's contract, and the evaluation runner's bookkeeping."""
import math

import numpy as np
import pytest

from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.controllers import controller_names, make_controller
from sncbf_mj.controllers.base import Decision
from sncbf_mj.evaluation.runner import evaluate, summarise_rows
from sncbf_mj.evaluation.specs import ControllerSpec, EvalProtocol, ScenarioSpec
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

CKPT = REPO_DIR / "checkpoints"
SETTINGS = {  # what each registered controller needs to run in the car scenario
    "sncbf": {"dynamics": str(CKPT / "dynamics_car.pt"), "barrier": str(CKPT / "sncbf_car_p2.pt")},
    "spfm": {"dynamics": str(CKPT / "dynamics_car.pt")},
    "smpc": {"dynamics": str(CKPT / "dynamics_car.pt"), "depth": 2, "branching": 8},
    "privileged_planner": {"grid": 3, "horizon": 5},
    "ppo": {"policy": str(CKPT / "ppo_car_crossing_p6.zip")},
    "sncbf_ppo": {"policy": str(CKPT / "ppo_car_crossing_p6.zip"),
                  "dynamics": str(CKPT / "dynamics_car.pt"), "barrier": str(CKPT / "sncbf_car_p2.pt")},
}
ROBOT = {"orca_robot": "holonomic"}  # ORCA commands a velocity; the rest drive the car


@pytest.mark.parametrize("name", controller_names("continuous"))
def test_every_registered_controller_drives_the_navigation_scenario(name):
    env = NavigationEnv(NavConfig(robot=ROBOT.get(name, "car"), n_pedestrians=4,
                                  arena_half_size=4.0))
    ctrl = make_controller(name, env, **SETTINGS.get(name, {}))
    obs = env.reset(seed=3)
    ctrl.reset(obs.ego)
    start = obs.ego[:2].copy()
    for _ in range(10):
        d = ctrl.decide(obs)
        assert isinstance(d, Decision)
        obs, info = env.step(d.action)  # raises on an out-of-bounds or malformed action
    assert np.linalg.norm(obs.ego[:2] - start) > 0.05, f"{name} never moved the robot"


def test_registry_names_unknown_controllers_and_settings():
    env = NavigationEnv(NavConfig(n_pedestrians=1))
    with pytest.raises(ValueError, match="unknown controller 'teleport'; choose one of"):
        make_controller("teleport", env)
    with pytest.raises(ValueError, match="has no setting"):
        make_controller("nominal", env, barrier="x.pt")
    with pytest.raises(ValueError, match="needs dynamics="):
        make_controller("spfm", env)
    with pytest.raises(ValueError, match="has no setting"):
        ControllerSpec("spfm", {"dynamic": "x.pt"})


def row(controller, seed, outcome, t=5.0, sep=0.4):
    return {"controller": controller, "seed": seed, "success": outcome == "goal",
            "outcome": outcome, "time": t, "time_to_goal": t if outcome == "goal" else math.nan,
            "min_separation": sep, "steps": 50}


def test_summarise_rows_averages_per_seed_figures():
    rows = [row("b", 0, "goal"), row("b", 0, "collision"), row("b", 1, "goal"), row("b", 1, "goal"),
            row("a", 0, "control_failure", sep=0.2), row("a", 0, "goal", t=3.0, sep=0.6),
            row("a", 1, "timeout"), row("a", 1, "timeout")]
    s = summarise_rows(rows)
    assert list(s) == ["b", "a"], "controllers in order of first appearance"
    assert s["b"]["failure_rate"]["mean"] == pytest.approx(0.25)  # seeds: 0.5 and 0.0
    assert s["b"]["failure_rate"]["std"] == pytest.approx(0.25)
    assert s["a"]["failure_rate"]["mean"] == pytest.approx(0.75)  # seeds: 0.5 and 1.0
    assert s["a"]["control_failures"]["mean"] == 0.5 and s["a"]["timeouts"]["mean"] == 1.0
    assert s["a"]["time_to_goal_mean_s"]["mean"] == pytest.approx(3.0)  # seed 1 has none
    assert s["a"]["min_separation_mean_m"]["mean"] == pytest.approx(0.4)
    assert s["a"]["seeds"] == 2 and s["a"]["episodes"] == 4
    with pytest.raises(ValueError, match="at least one row"):
        summarise_rows([])


def test_one_and_two_workers_give_identical_rows():
    scenario = ScenarioSpec(pedestrians=3, time_limit=3.0)
    controllers = [ControllerSpec("nominal"), ControllerSpec("spfm", SETTINGS["spfm"])]
    rows = {w: evaluate(scenario, controllers, EvalProtocol(seeds=(0, 1), episodes_per_seed=2, workers=w),
                        progress=False) for w in (1, 2)}
    assert len(rows[1]) == 8 and repr(rows[1]) == repr(rows[2])  # repr: nan == nan
    assert [r["controller"] for r in rows[1]] == ["nominal"] * 4 + ["spfm"] * 4


def test_bad_protocols_are_clear_errors():
    with pytest.raises(ValueError, match="seeds is empty"):
        EvalProtocol(seeds=())
    with pytest.raises(ValueError, match="episodes_per_seed"):
        EvalProtocol(episodes_per_seed=0)
    with pytest.raises(ValueError, match="unknown executor"):
        evaluate(ScenarioSpec(), [ControllerSpec("nominal")], EvalProtocol(executor="slurm"))


def test_exact_mcnemar_matches_the_binomial_tail():
    from sncbf_mj.evaluation.stats import exact_mcnemar, paired_failures
    assert exact_mcnemar(0, 0) == 1.0
    assert exact_mcnemar(0, 5) == pytest.approx(2 / 32)  # 2 * 0.5^5
    assert exact_mcnemar(26, 36) == pytest.approx(exact_mcnemar(36, 26))
    assert 0.2 < exact_mcnemar(26, 36) < 0.3  # the twin's --full figure in docs: p = 0.25
    rows = [row("a", 0, "goal") | {"episode": 0}, row("b", 0, "collision") | {"episode": 0},
            row("a", 0, "timeout") | {"episode": 1}, row("b", 0, "timeout") | {"episode": 1}]
    p = paired_failures(rows, "a", "b")
    assert (p["only_first_fails"], p["only_second_fails"], p["failures"]) == (0, 1, (1, 2))


def test_arenas_register_like_robots_and_controllers(monkeypatch):
    from sncbf_mj.scenarios import arenas
    from sncbf_mj.scenarios.crowdnav import CrowdNavEnv
    from sncbf_mj.training.barrier_data import DataConfig, make_env
    monkeypatch.setattr(arenas, "ARENAS", dict(arenas.ARENAS))
    square = arenas.Arena(half_size=6.0, route_half_size=2.0, min_goal_distance=3.0,
                          time_limit=12.0, pedestrian_goals="uniform")
    arenas.register_arena("square12", square)
    with pytest.raises(ValueError, match="registered already"):
        arenas.register_arena("square12", square)
    env = make_env(DataConfig(arena="square12", robot="dubins", pedestrians=3))
    assert env.config.arena_half_size == 6.0 and env.n_movers == 3
    obs = env.reset(seed=1)
    assert np.all(np.abs(obs.ego[:2]) <= 2.0 + 1e-9)  # the route lies in its central square
    crowd = make_env(DataConfig(arena="crowdnav", robot="holonomic", pedestrians=5))
    assert isinstance(crowd, CrowdNavEnv)
    with pytest.raises(ValueError, match="takes only"):
        arenas.get_arena("crowdnav").make_env("holonomic", 5, walls=True)
