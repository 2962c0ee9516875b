"""Reliability: bounds, flips, corrupt checkpoints, atomic outputs, bad numbers, found by
example and by property-based search (hypothesis)."""
import math
import subprocess
import sys

import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import place, standing_crowd
from sncbf_mj.common.checkpoints import CheckpointError
from sncbf_mj.common.io import StagedRun
from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.controllers import make_controller
from sncbf_mj.evaluation.episodes import run_episode
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.scenarios.gym_env import GymNavigationEnv
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

DYN = REPO_DIR / "checkpoints" / "dynamics_car.pt"
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])


# -- 1. every action inside the Gym space is accepted -----------------------------------
GYM = GymNavigationEnv(NavConfig(n_pedestrians=2))


def test_the_gym_space_bounds_themselves_are_accepted():
    GYM.reset(seed=0)
    for a in (GYM.action_space.high, GYM.action_space.low, np.float32([1.0, -1.0])):
        GYM.step(a)
    # the normalised bounds map exactly onto the car's own bounds
    assert np.array_equal(GYM.interface.to_robot_action(GYM.action_space.high),
                          GYM.env.robot.action_high)
    assert np.array_equal(GYM.interface.to_robot_action(GYM.action_space.low),
                          GYM.env.robot.action_low)
    with pytest.raises(ValueError, match=r"outside \[-1, 1\]"):
        GYM.step(np.float32([1.0001, 0.0]))


@FAST
@given(st.data())
def test_every_float32_inside_the_gym_space_is_accepted(data):
    lo, hi = GYM.action_space.low, GYM.action_space.high
    a = np.array([data.draw(st.floats(float(l), float(h), width=32)) for l, h in zip(lo, hi)],
                 dtype=np.float32)
    assert GYM.action_space.contains(a)
    GYM.reset(seed=1)
    GYM.step(a)


# -- 2. a robot that tips over is reported and ends the episode -------------------------
def upside_down(env):
    """Turn the car over in place (roll by pi about its forward axis)."""
    q = env.robot._qpos
    env.data.qpos[q + 2] = 0.2
    env.data.qpos[q + 3:q + 7] = (0.0, 1.0, 0.0, 0.0)


def test_a_flipped_car_is_reported_and_ends_the_episode():
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd()))
    place(env, peds=[(3.0, 3.0)])
    _, info = env.step([1.0, 0.0])
    assert info.upright and info.tilt < 0.05
    upside_down(env)
    _, info = env.step([1.0, 0.0])
    assert not info.upright and info.tilt > 2.5 and not info.collision

    def reset(seed):
        obs = place(env, peds=[(3.0, 3.0)], seed=seed)
        upside_down(env)
        return obs
    env.reset = reset
    result = run_episode(env, make_controller("nominal", env), 0)
    assert result.outcome == "flipped" and not result.success and result.steps == 1


def test_the_gym_env_terminates_on_a_flip():
    env = GymNavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd()))
    env.reset(seed=0)
    upside_down(env.env)
    _, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
    assert terminated and not truncated and not info["upright"] and reward < -9.0


# -- 3. corrupt checkpoints are refused -------------------------------------------------
def test_flipped_weight_bytes_nan_weights_and_missing_fields_are_refused(tmp_path):
    good = torch.load(DYN, map_location="cpu", weights_only=True)
    flipped = {**good, "weights": {k: v.clone() for k, v in good["weights"].items()}}
    w = flipped["weights"]["net.0.weight"].view(-1).view(torch.uint8)
    w[:64] ^= 0xFF  # 64 flipped bytes
    torch.save(flipped, tmp_path / "flipped.pt")
    with pytest.raises(CheckpointError, match="flipped.pt: the weights do not match their stored sha256"):
        load_dynamics(tmp_path / "flipped.pt")
    nan = {**good, "weights": {k: v.clone() for k, v in good["weights"].items()}}
    nan["weights"]["net.0.weight"][0, 0] = float("nan")
    from sncbf_mj.common.checkpoints import weights_digest
    nan["weights_sha256"] = weights_digest(nan["weights"])  # even with a matching digest
    torch.save(nan, tmp_path / "nan.pt")
    with pytest.raises(CheckpointError, match="nan.pt: weight 'net.0.weight' holds NaN"):
        load_dynamics(tmp_path / "nan.pt")
    torch.save({k: v for k, v in good.items() if k != "robot"}, tmp_path / "norobot.pt")
    with pytest.raises(CheckpointError, match=r"norobot.pt lacks the field\(s\) \['robot'\]"):
        load_dynamics(tmp_path / "norobot.pt")
    out = subprocess.run([sys.executable, "-m", "experiments.hardware_twin", "--dynamics",
                          str(tmp_path / "nan.pt"), "--seeds", "1", "--episodes", "1",
                          "--no-video", "--out", str(tmp_path / "twin"), "--no-progress"],
                         cwd=REPO_DIR, capture_output=True, text=True)
    assert out.returncode != 0 and "holds NaN" in out.stderr
    assert not (tmp_path / "twin").exists()


# -- 4. a run's files appear together or not at all -------------------------------------
def test_a_failed_run_leaves_the_previous_run_untouched_and_nothing_partial(tmp_path):
    run, video = tmp_path / "run", tmp_path / "v" / "clip.mp4"
    with StagedRun(run, "--out", {video: "--video"}) as stage:
        (stage.dir / "episodes.csv").write_text("old")
        stage.path_for(video).parent.mkdir(parents=True, exist_ok=True)
        stage.path_for(video).write_text("old video")
    assert (run / "episodes.csv").read_text() == "old" and video.read_text() == "old video"
    with pytest.raises(RuntimeError, match="encoder died"):
        with StagedRun(run, "--out", {video: "--video"}) as stage:
            (stage.dir / "episodes.csv").write_text("new")
            raise RuntimeError("encoder died")
    assert (run / "episodes.csv").read_text() == "old" and video.read_text() == "old video"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run", "v"], "no staging folders left"


def test_unwritable_outputs_fail_before_any_work(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("a file where a folder should be")  # unwritable even for root
    for module, args in (("experiments.hardware_twin", ["--out", str(blocker / "twin")]),
                         ("experiments.hardware_twin", ["--out", str(tmp_path / "t"),
                                                        "--video-name", str(blocker / "v.mp4")]),
                         ("experiments.fit_dynamics", ["--out", str(blocker / "d.pt"),
                                                       "--results", str(tmp_path / "r")])):
        out = subprocess.run([sys.executable, "-m", module, *args, "--no-progress"],
                             cwd=REPO_DIR, capture_output=True, text=True, timeout=60)
        assert out.returncode != 0 and "cannot write to" in out.stderr, out.stderr[-500:]
        assert "--out" in out.stderr or "--video-name" in out.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_a_failed_video_encode_leaves_no_partial_file(tmp_path, monkeypatch):
    from sncbf_mj.render import video as video_mod
    env = NavigationEnv(NavConfig(n_pedestrians=1))
    env.reset(seed=0)
    v = video_mod.EpisodeVideo(env.model, tmp_path / "x.mp4", width=64, height=48)
    v.capture(env.data, np.zeros(2), np.ones(2))

    def broken_writer(*a, **k):
        (tmp_path / "x.partial.mp4").write_bytes(b"half")
        raise OSError("Broken pipe")
    monkeypatch.setattr(video_mod.imageio, "get_writer", broken_writer)
    with pytest.raises(OSError):
        v.close()
    assert list(tmp_path.iterdir()) == []


# -- 5. bad numbers are clear errors naming the setting ---------------------------------
@pytest.mark.parametrize("action, error, message", [
    (["1.0", "0.1"], TypeError, "real numbers"),
    ([1.0 + 2j, 0.0], TypeError, "real numbers"),
    ([True, False], TypeError, "real numbers"),
])
def test_actions_that_are_not_real_numbers_are_refused(action, error, message):
    env = NavigationEnv(NavConfig(n_pedestrians=1))
    env.reset(seed=0)
    with pytest.raises(error, match=message):
        env.step(action)


@pytest.mark.parametrize("kw, error, message", [
    ({"control_dt": float("nan")}, ValueError, "NavConfig.control_dt must be finite"),
    ({"control_dt": float("inf")}, ValueError, "NavConfig.control_dt must be finite"),
    ({"n_pedestrians": 2.5}, TypeError, "NavConfig.n_pedestrians must be a whole number"),
    ({"arena_half_size": -3.0}, ValueError, "NavConfig.arena_half_size must be >= 0.5"),
    ({"time_limit": 0.0}, ValueError, "NavConfig.time_limit must be > 0"),
])
def test_bad_scenario_numbers_name_the_setting(kw, error, message):
    with pytest.raises(error, match=message):
        NavConfig(**kw)


@pytest.mark.parametrize("module, args, message", [
    ("experiments.hardware_twin", ["--episodes", "0"], "--episodes must be >= 1, got 0"),
    ("experiments.hardware_twin", ["--seeds", "0"], "--seeds must be >= 1, got 0"),
    ("experiments.hardware_twin", ["--train-workers", "-1"], "--train-workers must be >= 0"),
    ("experiments.hardware_twin", ["--train-seed", "20"], "add --train, or drop --train-seed"),
    ("experiments.train_sncbf", ["--robot", "tank"], "robot 'tank' is not a robot; choose one of"),
    ("experiments.fit_dynamics", ["--robot", "tank"], "--robot 'tank' is not a robot"),
    ("experiments.hardware_twin", ["--room-half-size", "nan"], "--room-half-size must be finite"),
])
def test_bad_command_line_values_are_usage_errors_naming_the_flag(module, args, message, capsys):
    import importlib
    with pytest.raises(SystemExit) as e:
        importlib.import_module(module).parse_args(args)
    err = capsys.readouterr().err
    assert e.value.code == 2 and message in err, err
    assert "fit_dynamics --robot tank" not in err, "no advice to fit dynamics for a robot that is not one"


# -- property-based: malformed actions and configs only ever give clear errors ----------
junk = st.one_of(st.none(), st.booleans(), st.text(max_size=3), st.complex_numbers(),
                 st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6),
                 st.lists(st.floats(allow_nan=True, allow_infinity=True), max_size=4),
                 st.lists(st.text(max_size=2), min_size=2, max_size=2),
                 st.lists(st.complex_numbers(), min_size=2, max_size=2))
ENV = NavigationEnv(NavConfig(n_pedestrians=2))


@FAST
@given(junk)
def test_any_malformed_action_is_a_clear_error_or_a_valid_step(action):
    ENV.reset(seed=0)
    try:
        ENV.step(action)
    except (ValueError, TypeError) as exc:
        assert "action" in str(exc) or "car:" in str(exc), exc
    else:
        a = np.asarray(action, dtype=float)
        assert a.shape == (2,) and np.all(np.isfinite(a))


FIELDS = ["n_pedestrians", "arena_half_size", "control_dt", "timestep", "history_len",
          "time_limit", "goal_tolerance", "min_goal_distance", "spawn_clearance", "flip_tilt"]


@FAST
@given(st.sampled_from(FIELDS), st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                          st.integers(-5, 5), st.text(max_size=3), st.none()))
def test_any_scenario_value_is_accepted_or_refused_by_name(field, value):
    try:
        NavConfig(**{field: value})
    except (ValueError, TypeError) as exc:
        assert f"NavConfig.{field}" in str(exc) or field in str(exc), exc


@FAST
@given(st.sampled_from(["--seeds", "--episodes", "--pedestrians", "--candidates", "--seed",
                        "--room-half-size", "--time-limit", "--members"]),
       st.one_of(st.text(min_size=1, max_size=4).filter(lambda s: not s.startswith("-")),
                 st.integers(-3, 3).map(str), st.sampled_from(["nan", "inf", "-inf", "1e9", "0.5"])))
def test_the_twin_command_line_accepts_a_value_or_exits_with_a_usage_error(flag, value):
    from experiments import hardware_twin
    try:
        hardware_twin.parse_args([flag, value])
    except SystemExit as e:
        assert e.code == 2


@FAST
@given(st.sampled_from(["--episodes", "--epochs", "--refine-rounds", "--gamma", "--kappa", "--lr",
                        "--lr-final", "--history-len", "--sensing-radius", "--ego-lead",
                        "--held-out-fraction", "--refine-horizon", "--seed", "--robot",
                        "--pedestrians", "--cruise-speed-range", "--policies"]),
       st.lists(st.one_of(st.integers(-3, 3).map(str),
                          st.sampled_from(["nan", "inf", "0.5", "1e9", "car", "tank", "goal_seeking"])),
                min_size=1, max_size=3))
def test_the_training_command_line_accepts_values_or_exits_with_a_usage_error(flag, values):
    from experiments import train_sncbf
    try:
        train_sncbf.parse_args([flag, *values])
    except SystemExit as e:
        assert e.code == 2


def test_a_csv_of_rows_from_two_versions_of_a_job_keeps_every_column(tmp_path):
    import csv
    from sncbf_mj.common.io import write_csv_atomic
    old = {"seed": 0, "outcome": "goal"}
    new = {"seed": 1, "outcome": "collision", "empty_feasible": 2}
    for rows in ([old, new], [new, old]):  # whichever comes first
        path = write_csv_atomic(tmp_path / "e.csv", rows)
        with open(path, newline="") as f:
            back = list(csv.DictReader(f))
        assert [r["seed"] for r in back] == [str(r["seed"]) for r in rows]
        assert {r["seed"]: r["empty_feasible"] for r in back} == {"0": "", "1": "2"}
