"""Each experiment runs end to end at a tiny budget, in a subprocess."""
import json
import subprocess
import sys

import imageio.v2 as imageio

from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.common.paths import REPO_DIR


def run(*args):
    out = subprocess.run([sys.executable, "-m", *args], cwd=REPO_DIR, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    return out


def test_crowd_demo_writes_a_video_and_summary(tmp_path):
    video = tmp_path / "demo.mp4"
    run("experiments.crowd_demo", "--seconds", "1.5", "--pedestrians", "5", "--width", "160",
        "--height", "120", "--video", str(video), "--seed", "3")
    assert len(imageio.mimread(video)) == 15
    summary = json.loads(video.with_suffix(".json").read_text())
    assert summary["seed"] == 3 and summary["git"]


def test_fit_dynamics_writes_checkpoint_and_report(tmp_path):
    ckpt = tmp_path / "d.pt"
    run("experiments.fit_dynamics", "--robot", "dubins", "--episodes", "6", "--epochs", "3",
        "--hidden", "16", "--layers", "1", "--out", str(ckpt), "--results", str(tmp_path / "r"))
    model, meta = load_dynamics(ckpt, robot="dubins")
    assert meta["extra"]["fit"]["epochs"] == 3
    for name in ("accuracy.csv", "accuracy.md", "learning.csv", "rollouts.png", "rollouts.npz",
                 "report.json"):
        assert (tmp_path / "r" / name).is_file(), name


def test_train_sncbf_runs_both_phases_and_resumes(tmp_path):
    ckpt, run_dir = tmp_path / "b.pt", tmp_path / "run"
    args = ("experiments.train_sncbf", "--robot", "car", "--pedestrians", "2", "--episodes", "4",
            "--epochs", "2", "--refine-rounds", "1", "--refine-epochs", "1", "--onpolicy-episodes", "1",
            "--test-episodes", "1", "--test-pedestrians", "2", "--label-viability-horizon", "4",
            "--out", str(ckpt), "--run-dir", str(run_dir), "--no-progress")
    first = run(*args)
    report = json.loads((run_dir / "report.json").read_text())
    assert report["class_balance"]["all"]["pairs"] > 0
    # viability labels only add unsafe pairs, to the collected data and to each
    # round's on-policy data (mining)
    contact, labelled = report["class_balance"]["contact_labels"], report["class_balance"]["all"]
    assert labelled["pairs"] == contact["pairs"] and labelled["unsafe"] >= contact["unsafe"]
    assert "on-policy viability labels" in first.stdout
    assert len(report["refinement"]) == 1
    assert {"safe_accuracy", "cbf_violation_fraction"} <= set(report["quality_after_refinement"])
    test = report["deployed_test"]  # the trained barrier deployed, with its set's invariance
    assert 0.0 <= test["failure_rate"] <= 1.0 and test["phase"] == "final"
    assert 0.0 <= test["forward_invariance"] <= 1.0 and test["empty_per_100"] >= 0.0
    for name in ("learning.csv", "learning.png", "landscape.png"):
        assert (run_dir / name).is_file(), name
    assert (tmp_path / "run.resume.pt").is_file()  # beside the run folder, for --resume
    from sncbf_mj.models.barrier_checkpoint import load_sncbf
    model, meta = load_sncbf(ckpt, robot="car", history_len=8)
    assert meta["extra"]["class_balance"]
    out = run(*args, "--resume")
    assert "resumed from" in out.stdout


def test_hardware_twin_runs_end_to_end_and_writes_table_and_video(tmp_path):
    video = tmp_path / "twin.mp4"
    out = run("experiments.hardware_twin", "--seeds", "1", "--episodes", "1", "--workers", "1",
              "--out", str(tmp_path / "twin"), "--video-name", str(video), "--no-progress")
    assert "failure rate" in out.stdout and "1 seeds x 1 episodes" in out.stdout
    for c in ("sncbf", "nominal", "spfm"):
        assert c in out.stdout
    summary = json.loads((tmp_path / "twin" / "summary.json").read_text())
    assert set(summary["summary"]) == {"sncbf", "planner_alone", "sncbf_paper", "nominal", "spfm",
                                       "floor (privileged)"}
    assert [p["second"] for p in summary["paired"]] == ["planner_alone", "sncbf_paper", "spfm"]
    assert all(p["episodes"] == 1 for p in summary["paired"])
    assert (tmp_path / "twin" / "episodes.csv").is_file()
    frames = imageio.mimread(video)
    assert len(frames) == summary["video"]["episode"]["steps"] + 1
    pair = imageio.mimread(summary["video"]["side_by_side"])
    longest = max(summary["video"]["episode"]["steps"], summary["video"]["spfm_episode"]["steps"])
    assert len(pair) == longest + 1 and pair[0].shape[1] == 2 * frames[0].shape[1] + 8
    assert frames[0][:20, :60].mean() < 80, "the text band is drawn in the top-left corner"


def test_baselines_runs_every_row_at_a_tiny_size(tmp_path):
    out = run("experiments.baselines", "--robot", "dubins", "--seeds", "1", "--episodes", "1",
              "--workers", "1", "--smpc-depth", "1", "--smpc-branching", "8", "--no-floor",
              "--out", str(tmp_path / "b"), "--no-progress")
    summary = json.loads((tmp_path / "b" / "summary.json").read_text())
    assert set(summary["summary"]) == {"spfm", "gpfm [analytic]", "smpc d1 b8", "nominal"}
    assert "no SN-CBF row" in out.stdout and "train_sncbf --robot dubins" in out.stdout
    assert all(v > 0 for v in summary["decision_ms"].values())


def test_train_sncbf_trains_a_bmacbf_in_the_crossing_arena(tmp_path):
    ckpt, run_dir = tmp_path / "m.pt", tmp_path / "run"
    run("experiments.train_sncbf", "--robot", "dubins", "--arena", "crossing", "--model", "bmacbf",
        "--episodes", "6", "--epochs", "2", "--refine-rounds", "1", "--refine-epochs", "1",
        "--test-episodes", "1", "--test-pedestrians", "2",
        "--out", str(ckpt), "--run-dir", str(run_dir), "--no-progress")
    report = json.loads((run_dir / "report.json").read_text())
    assert report["model"] == "bmacbf" and len(report["refinement"]) == 1
    assert report["config"]["data"]["arena"] == "crossing"
    from sncbf_mj.models.barrier_checkpoint import load_sncbf
    from sncbf_mj.models.bmacbf import BMACBF
    model, meta = load_sncbf(ckpt, robot="dubins")
    assert isinstance(model, BMACBF)
    assert model.trained_with.sensing_radius == 2.2  # the Dubins robot's fitted radius


def test_narrow_corridor_runs_and_sncbf_passes_the_first_variants(tmp_path, monkeypatch):
    from experiments import narrow_corridor
    monkeypatch.setattr(narrow_corridor, "RESULTS_DIR", tmp_path)
    out = narrow_corridor.main(narrow_corridor.parse_args(["--variants", "2", "--no-progress"]))
    assert (tmp_path / "narrow_corridor" / "corridor.png").is_file()
    assert out["outcomes"]["sncbf / dubins"].get("goal", 0) == 2
    assert set(out["bands"]) == {"dubins", "car"}
