"""The density study's scene calibration: candidate scenes reach the episodes, and the
calibration reports the floor's and the nominal's failure rates from real episodes."""
import csv
import json

import numpy as np
import pytest

from experiments import calibrate_density
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
from sncbf_mj.evaluation.sweep import SweepJob


def test_scene_settings_reach_the_crowd_and_keep_default_keys():
    spec = calibrate_density.Scene(20.0, 0.2, 1.0, "reactive").spec("car", 30)
    env = spec.make()
    crowd = env.config.crowd
    assert (env.config.arena_half_size, crowd.radius, crowd.speed_range, crowd.sees_robot) == \
        (20.0, 0.2, (calibrate_density.SPEED_LOW, 1.0), True)
    obs = env.reset(seed=1)
    assert obs.obstacles_world.shape[0] == 30
    assert np.all((env.crowd.pref_speed >= 0.5) & (env.crowd.pref_speed <= 1.0))
    assert np.max(np.abs(obs.obstacles_world[:, -1, :2])) > 13.5  # the larger arena is filled
    # a job is identified by the scenario's non-default fields only, so a field added with
    # a default leaves every earlier key as it was
    plain = SweepJob(ScenarioSpec("dubins", 60, arena="crossing"), ControllerSpec("nominal"), 0, 1)
    other = SweepJob(ScenarioSpec("dubins", 60, arena="crossing", pedestrian_radius=0.2),
                     ControllerSpec("nominal"), 0, 1)
    assert plain.describe()["scenario"] == {"type": "ScenarioSpec", "robot": "dubins",
                                            "pedestrians": 60, "arena": "crossing"}
    assert other.describe()["scenario"] == {**plain.describe()["scenario"], "pedestrian_radius": 0.2}
    assert plain.key() != other.key()


def test_out_of_human_range_settings_are_refused_with_the_fix():
    with pytest.raises(ValueError, match="human values"):
        calibrate_density.Args(radii=(0.5,))
    with pytest.raises(ValueError, match="walking speeds"):
        calibrate_density.Args(top_speeds=(3.0,))
    with pytest.raises(ValueError, match="--crowds"):
        calibrate_density.Args(crowds=("panicked",))
    with pytest.raises(ValueError, match="--densities .*given twice"):
        calibrate_density.Args(densities=(6, 6))


def test_a_tiny_calibration_reports_floor_and_nominal_rates_from_episodes(tmp_path):
    a = calibrate_density.Args(robots=("single_integrator",), densities=(2, 4), half_sizes=(8.0,),
                               crowds=("blind",), seeds=1, episodes=2, workers=1,
                               stop_early=False, root=str(tmp_path), name="tiny", progress=False)
    summary = calibrate_density.main(a)
    run = tmp_path / "tiny"
    assert sorted(p.name for p in run.iterdir()) == ["episodes.csv", "summary.json", "table.txt"]
    (result,) = summary["results"]
    assert set(result["nominal"]) == {2} and set(result["floor"]) == {2, 4}
    with open(run / "episodes.csv") as f:
        rows = list(csv.DictReader(f))
    # 2 episodes each: the nominal at 2, the floor at 4 and at 2
    assert len(rows) == 6
    for kind, n in (("nominal", 2), ("floor", 2), ("floor", 4)):
        label = "nominal" if kind == "nominal" else calibrate_density.FLOOR.row_name
        cell = [r for r in rows if r["controller"] == label and int(r["pedestrians"]) == n]
        assert len(cell) == 2 and {r["scene_half_size"] for r in cell} == {"8.0"}
        fails = sum(r["success"] != "True" for r in cell)
        assert result[kind][n]["failure_rate"] == fails / 2
    table = (run / "table.txt").read_text()
    assert "floor@4" in table and "nominal@2" in table
    assert json.loads((run / "summary.json").read_text())["criteria"]["floor_max"] == calibrate_density.FLOOR_MAX
    # qualifying needs every cell to meet its criterion
    ok = (result["nominal"][2]["failure_rate"] >= calibrate_density.NOMINAL_MIN
          and all(c["failure_rate"] <= calibrate_density.FLOOR_MAX for c in result["floor"].values()))
    assert result["qualifies"] == ok


def test_the_floor_can_be_made_stronger_and_bad_settings_name_the_flag():
    spec = calibrate_density.floor_spec('{"horizon": 20, "lead_in": 5}')
    assert spec.settings == {"horizon": 20, "lead_in": 5}
    assert spec.row_name == calibrate_density.FLOOR.row_name
    assert calibrate_density.floor_spec("") is calibrate_density.FLOOR
    with pytest.raises(ValueError, match="--floor: not JSON"):
        calibrate_density.Args(floor="{horizon: 20}")
    with pytest.raises(ValueError, match="--floor"):
        calibrate_density.Args(floor='{"horizons": 20}')
    with pytest.raises(ValueError, match="--floor"):
        calibrate_density.Args(floor='{"horizon": 20.5}')
    with pytest.raises(ValueError, match="--floor"):
        calibrate_density.Args(floor='{"lead_in": 20}')


def test_route_scale_lengthens_routes_and_the_clock_and_must_fit_the_arena():
    env = calibrate_density.Scene(13.5, 0.3, 1.5, "blind", route_scale=2.0).spec("car", 6).make()
    assert (env.config.route_half_size, env.config.min_goal_distance, env.config.time_limit) == \
        (10.0, 12.0, 50.0)
    env.reset(seed=0)
    start = env.robot.position(env.robot.read_state(env.data))
    assert np.linalg.norm(env.goal - start) >= 12.0
    with pytest.raises(ValueError, match="does not fit"):
        calibrate_density.Args(half_sizes=(8.0,), route_scales=(2.0,))


def test_each_robot_is_judged_on_its_own_cells(tmp_path, monkeypatch):
    # without stopping early, a robot whose 1x scene is trivial fails, and the next robot,
    # whose cells all meet their criteria, still qualifies on its own
    def outcomes(jobs, *args, **kwargs):
        job = jobs[0]
        fails = job.scenario.robot == "dubins" and job.controller.name == "nominal"
        return [{"success": not fails, "outcome": "collision" if fails else "goal",
                 "robot": job.scenario.robot}]
    monkeypatch.setattr(calibrate_density, "run_sweep", outcomes)
    a = calibrate_density.Args(robots=("single_integrator", "dubins"), densities=(1,),
                               crowds=("blind",), seeds=1, episodes=1, workers=1,
                               stop_early=False, progress=False)
    _, results = calibrate_density.calibrate(a, calibrate_density.JobStore(tmp_path))
    assert [(r["robot"], r["qualifies"]) for r in results] == [("single_integrator", False),
                                                               ("dubins", True)]


def test_a_reactive_crowd_that_sees_a_smaller_robot_passes_closer():
    """A pedestrian walking at a standing car swerves round the disc it sees: seen at
    0.3 of its radius, it passes closer (and touches the car)."""
    closest = {}
    for scale in (None, 0.3):
        spec = ScenarioSpec("car", 1, pedestrians_see_robot=True, seen_radius_scale=scale)
        env = spec.make()
        env.reset_to(np.zeros(2), 0.0, np.array([4.0, 4.0]), np.array([[3.0, 0.05]]),
                     np.random.default_rng(0))
        gaps, hit = [], False
        for _ in range(60):
            env.crowd.goal[:] = [[-3.0, 0.05]]
            obs, info = env.step([0.0, 0.0])
            gaps.append(np.linalg.norm(obs.obstacles_world[0, -1, :2]))
            hit |= info.collision
        closest[scale] = (min(gaps), hit)
    assert closest[None][0] > closest[0.3][0] + 0.1
    assert not closest[None][1] and closest[0.3][1]
    with pytest.raises(ValueError, match="needs pedestrians_see_robot"):
        ScenarioSpec("car", 1, seen_radius_scale=0.5)
    with pytest.raises(ValueError, match="--seen-scales shapes a reactive crowd"):
        calibrate_density.Args(crowds=("blind",), seen_scales=(0.5,))
    scenes = calibrate_density.Args(crowds=("blind", "reactive"), seen_scales=(1.0, 0.5)).scenes()
    assert [(s.crowd, s.seen_scale) for s in scenes] == [("blind", 1.0), ("reactive", 1.0),
                                                         ("reactive", 0.5)]
