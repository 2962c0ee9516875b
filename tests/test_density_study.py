"""The density study's arena, sweep store and executors."""
import json
import os
import signal
import subprocess
import sys
from pathlib import Path
import time

import numpy as np
import pytest

from experiments import density_study
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
from sncbf_mj.evaluation.sweep import JobStore, SweepJob, run_sweep
from sncbf_mj.movers.spawn import sample_separated
from sncbf_mj.scenarios.arenas import ARENAS, DENSITIES
from sncbf_mj.scenarios.navigation import NavigationEnv
from sncbf_mj.scenarios.sensing import fitted_sensing_radius

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_600_pedestrians_fit_the_crossing_arena_at_at_most_a_quarter_coverage():
    arena = ARENAS["crossing"]
    n, r = max(DENSITIES), arena.pedestrian_radius
    assert n * np.pi * r * r / (2 * arena.half_size) ** 2 <= 0.25
    env = NavigationEnv(arena.nav_config("car", n))
    obs = env.reset(seed=3)
    xy = obs.obstacles_world[:, -1, :2]
    gaps = np.linalg.norm(xy[:, None] - xy[None], axis=-1) + np.eye(n) * 1e9
    assert gaps.min() >= 2 * r - 1e-9
    start = env.robot.position(obs.ego)
    assert np.max(np.abs(start)) <= arena.route_half_size
    assert np.linalg.norm(env.goal - start) >= arena.min_goal_distance


def test_crossing_goals_lie_across_the_robots_route():
    env = NavigationEnv(ARENAS["crossing"].nav_config("dubins", 60))
    obs = env.reset(seed=0)
    a, b = env.crowd.route
    u = (b - a) / np.linalg.norm(b - a)
    side = lambda p: np.sign((p - a) @ np.array([-u[1], u[0]]))
    start_side, goal_side = side(obs.obstacles_world[:, -1, :2]), side(env.crowd.goal)
    assert np.mean(start_side != goal_side) > 0.95
    h = ARENAS["crossing"].half_size - env.crowd.config.goal_margin
    assert np.all(np.abs(env.crowd.goal) <= h + 1e-9)


def test_fitted_sensing_radius_grows_with_speed_and_braking_distance():
    r = {name: fitted_sensing_radius(name) for name in ("single_integrator", "dubins", "car",
                                                       "double_integrator")}
    assert r["single_integrator"] < r["car"] < r["double_integrator"]
    assert r["dubins"] < r["car"]


def _jobs(seeds=(0, 1), densities=(6, 12)):
    return [SweepJob(ScenarioSpec("dubins", n, arena="crossing", time_limit=3.0),
                     ControllerSpec("nominal"), s, 2) for n in densities for s in seeds]


def test_job_key_changes_with_any_setting_and_rows_are_stored(tmp_path):
    a, b = _jobs(seeds=(0,), densities=(6,))[0], _jobs(seeds=(1,), densities=(6,))[0]
    assert a.key() != b.key() and a.key() == _jobs(seeds=(0,), densities=(6,))[0].key()
    store = JobStore(tmp_path)
    rows = run_sweep([a], store, workers=1, progress=False)
    assert len(rows) == 2 and json.dumps(store.load(a)) == json.dumps(rows)
    assert {r["pedestrians"] for r in rows} == {6} and rows[0]["arena"] == "crossing"


def test_a_tiny_grid_on_a_real_local_ray_gives_the_local_pools_rows(tmp_path):
    jobs = _jobs()
    local = run_sweep(jobs, JobStore(tmp_path / "local"), "local", workers=2, progress=False)
    ray_rows = run_sweep(jobs, JobStore(tmp_path / "ray"), "ray", workers=2, progress=False)
    assert json.dumps(ray_rows) == json.dumps(local)
    assert len(local) == 8


def test_a_sweep_killed_halfway_resumes_to_the_same_rows(tmp_path):
    argv = ["--robots", "dubins", "--controllers", "nominal", "spfm", "--densities", "6", "30",
            "--seeds", "2", "--episodes", "1", "--workers", "1", "--no-progress"]
    jobs_dir = tmp_path / "killed" / "jobs"
    proc = subprocess.Popen([sys.executable, "-m", "experiments.density_study", *argv,
                             "--root", str(tmp_path / "killed")], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.time() + 120
    while time.time() < deadline and not (jobs_dir.is_dir() and any(jobs_dir.glob("*.json"))):
        time.sleep(0.05)
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    done = len(list(jobs_dir.glob("*.json")))
    assert 1 <= done < 8, f"the kill should land mid-sweep, found {done} of 8 jobs done"
    assert not (tmp_path / "killed" / "default").exists()  # no partial run folder
    assert not list((tmp_path / "killed").glob(".default.staging-*"))  # staging cleaned up
    resumed = density_study.main(density_study.parse_args(argv + ["--root", str(tmp_path / "killed")]))
    fresh = density_study.main(density_study.parse_args(argv + ["--root", str(tmp_path / "fresh")]))
    read = lambda root: (root / "default" / "episodes.csv").read_text()
    assert read(tmp_path / "killed") == read(tmp_path / "fresh")
    assert json.dumps(resumed["summary"]) == json.dumps(fresh["summary"])


def test_unknown_rows_and_missing_barriers_are_clear_errors(tmp_path, monkeypatch):
    with pytest.raises(ValueError, match="--controllers"):
        density_study.Args(controllers=("teleport",))
    monkeypatch.setattr(density_study, "barrier_path",
                        lambda robot, model="sncbf", draw=0: tmp_path / f"none{draw}.pt")
    with pytest.raises(ValueError, match="train it with `python -m experiments.train_sncbf"):
        density_study.controller_spec("sncbf", "car")
    with pytest.raises(ValueError, match="--model sncbf --seed 2`"):  # another draw's command
        density_study.controller_spec("sncbf", "car", draw=2)


def test_a_draw_selects_the_barriers_trained_with_that_seed():
    assert density_study.barrier_path("car", "bmacbf", 0).name == "bmacbf_car_crossing_p6.pt"
    assert density_study.barrier_path("car", "sncbf", 2).name == "sncbf_car_crossing_p6_s2.pt"
    with pytest.raises(ValueError, match="--draw"):
        density_study.Args(draw=-1)


def test_ppo_rows_join_the_study_with_their_own_figure(tmp_path, monkeypatch, tiny_ppo_car):
    monkeypatch.setattr(density_study, "ppo_path", lambda robot: Path(tiny_ppo_car))
    argv = ["--robots", "car", "--densities", "6", "--controllers", "sncbf", "ppo", "sncbf_ppo",
            "--seeds", "1", "--episodes", "2", "--workers", "1", "--no-progress",
            "--root", str(tmp_path)]
    result = density_study.main(density_study.parse_args(argv))
    assert set(result["summary"]["car"][6]["controllers"]) == {"sncbf", "ppo", "sncbf_ppo"}
    assert any(p["first"] == "sncbf_ppo" and p["rival"] == "ppo" for p in result["paired_tests"])
    assert (tmp_path / "default" / "fig6_ppo.png").is_file()
    assert tiny_ppo_car in result["checkpoints"]


def test_missing_ppo_policies_are_an_error_or_skipped_at_full_scale(tmp_path, monkeypatch):
    monkeypatch.setattr(density_study, "ppo_path", lambda robot: tmp_path / "none.zip")
    with pytest.raises(ValueError, match="python -m experiments.train_ppo --robot dubins"):
        density_study.controller_spec("ppo", "dubins")
    a = density_study.Args(robots=("dubins",), densities=(6,), controllers=("nominal", "ppo"),
                           ppo_where_trained=True, seeds=1, episodes=1)
    assert {j.controller.row_name for j in density_study.build_jobs(a)} == {"nominal"}


def test_the_study_runs_the_ablation_rows_on_the_same_episodes(tmp_path):
    """sncbf (the filter over the deployed planner), planner_alone (that planner, no
    barrier) and sncbf_paper (the paper's controller) meet the same episodes, and the
    barrier's share is tested pairwise."""
    argv = ["--robots", "dubins", "--densities", "6", "--controllers", "sncbf", "planner_alone",
            "sncbf_paper", "--seeds", "1", "--episodes", "2", "--workers", "1", "--no-progress",
            "--root", str(tmp_path)]
    result = density_study.main(density_study.parse_args(argv))
    rows = result["summary"]["dubins"][6]["controllers"]
    assert set(rows) == {"sncbf", "planner_alone", "sncbf_paper"}
    test = next(p for p in result["paired_tests"] if p["rival"] == "planner_alone")
    assert test["first"] == "sncbf" and test["episodes"] == 2
    alone = density_study.controller_spec("planner_alone", "dubins").settings["config"]
    sncbf = density_study.controller_spec("sncbf", "dubins").settings["config"]
    assert not alone.filter.enabled and alone.planner == sncbf.planner
    assert "planner_alone" in (tmp_path / "default" / "table.txt").read_text()


def test_the_full_grid_builds_and_is_estimated_without_a_policy_for_every_robot():
    """--full runs the PPO rows only where a policy is shipped; estimating its wall time
    must not ask for the missing ones."""
    from experiments import density_study
    full = density_study.Args(full=True).resolved()
    jobs = density_study.build_jobs(full)
    robots_with_ppo = {j.scenario.robot for j in jobs if j.controller.name == "ppo"}
    assert robots_with_ppo and robots_with_ppo < set(full.robots)
    assert density_study.estimate_seconds(full, jobs) > 0
