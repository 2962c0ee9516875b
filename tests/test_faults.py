"""Faults, not just bad input: exact clearance whatever the culling, copied envs that
stay in step, a run folder that survives a failed commit, sweeps killed with SIGKILL
at chosen points, full disks, corrupt job files and a Ray worker that dies."""
import copy
import errno
import json
import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from conftest import place
from experiments import density_study
from sncbf_mj.common.io import StagedRun
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
from sncbf_mj.evaluation.sweep import JobStore, SweepJob, run_sweep
from sncbf_mj.scenarios.gym_env import GymNavigationEnv
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.sim.physics import CLEARANCE_CAP

REPO = Path(__file__).resolve().parents[1]
DRIVER = REPO / "tests" / "fault_driver.py"


# -- 1. clearance: exact, whatever the culling --------------------------------------------
def test_clearance_is_the_same_with_and_without_culling():
    for seed in (7006000, 1, 2):
        runs = []
        for cull in (True, False):
            env = NavigationEnv(NavConfig(n_pedestrians=6, arena_half_size=4.0, cull_contacts=cull))
            env.reset(seed=seed)
            runs.append([env.step([1.0, 0.3 * np.sin(k)])[1] for k in range(40)])
        culled, full = runs
        assert [a.clearance for a in culled] == [b.clearance for b in full]
        assert [a.collision for a in culled] == [b.collision for b in full]
        assert min(a.clearance for a in culled) < 1.0, "the robot should pass near someone"
        assert sum(a.clearance < CLEARANCE_CAP for a in culled) >= 20


def test_clearance_matches_the_closed_form_distance_of_disc_and_capsules():
    """Single integrator (a 0.25 m cylinder) at rest among walking capsules: the
    clearance is the planar centre distance minus both radii, at the end of the period."""
    env = NavigationEnv(NavConfig(robot="single_integrator", n_pedestrians=8, arena_half_size=5.0))
    radius, checked = env.obstacle_radius(), []
    for seed in range(5):
        env.reset(seed=seed)
        for _ in range(60):
            obs, info = env.step([0.0, 0.0])
            if info.collision:  # pushed: the disc is no longer at rest
                break
            gap = np.linalg.norm(env.physics.pedestrian_xy() - obs.ego[:2], axis=1) - 0.25 - radius
            assert info.clearance == pytest.approx(min(CLEARANCE_CAP, gap.min()), abs=1e-6)
            checked.append(gap.min())
    assert len(checked) >= 100 and min(checked) < 0.3, "people should walk close by"


# -- 2. a copied Gym env stays in step, episode after episode -----------------------------
@pytest.mark.parametrize("clone", ["pickle", "deepcopy"])
def test_a_copied_gym_env_gives_the_originals_next_episodes(clone):
    env = GymNavigationEnv(robot="dubins", n_pedestrians=6, arena="room")
    env.reset(seed=11)
    a = np.float32([0.4, 0.2])
    for _ in range(3):
        env.step(a)
    twin = pickle.loads(pickle.dumps(env)) if clone == "pickle" else copy.deepcopy(env)
    before = env.np_random.bit_generator.state["state"]["state"]
    for episode in range(4):  # the rest of this one, then 3 new episodes
        if episode:
            o1, o2 = env.reset()[0], twin.reset()[0]
            for key in o1:
                np.testing.assert_array_equal(o1[key], o2[key])
        for _ in range(80):
            o1, r1, d1, t1, _ = env.step(a)
            o2, r2, d2, t2, _ = twin.step(a)
            assert (r1, d1, t1) == (r2, d2, t2)
            for key in o1:
                np.testing.assert_array_equal(o1[key], o2[key])
            if d1 or t1:
                break
        if episode == 0:  # pedestrians drew new goals: the shared generator moved
            assert env.np_random.bit_generator.state["state"]["state"] != before
    assert env.np_random.bit_generator.state == twin.np_random.bit_generator.state


# -- 3. a failed commit keeps the previous run ---------------------------------------------
def test_a_failed_final_rename_leaves_the_previous_run_untouched(tmp_path, monkeypatch):
    run, video = tmp_path / "run", tmp_path / "v" / "clip.mp4"
    with StagedRun(run, "--out", {video: "--video"}) as stage:
        (stage.dir / "episodes.csv").write_text("old")
        stage.path_for(video).parent.mkdir(parents=True, exist_ok=True)
        stage.path_for(video).write_text("old video")
    replace = os.replace

    def failing(src, dst, *a, **k):
        if ".staging-" in Path(src).name and Path(dst) == run:
            raise OSError(errno.EXDEV, "Invalid cross-device link")
        return replace(src, dst, *a, **k)
    monkeypatch.setattr(os, "replace", failing)
    with pytest.raises(OSError, match=r"the previous run is untouched in .*run; the new files "
                                      r"are in .*run\.unplaced-\d+") as e:
        with StagedRun(run, "--out", {video: "--video"}) as stage:
            (stage.dir / "episodes.csv").write_text("new")
            stage.path_for(video).parent.mkdir(parents=True, exist_ok=True)
            stage.path_for(video).write_text("new video")
    monkeypatch.undo()
    assert (run / "episodes.csv").read_text() == "old" and video.read_text() == "old video"
    unplaced = Path(str(e.value).split("the new files are in ")[1].split(" ")[0])
    assert (unplaced / "episodes.csv").read_text() == "new"
    assert (unplaced / ".extra" / "clip.mp4").read_text() == "new video"
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")], "no hidden folders"


# -- 4. sweeps killed with SIGKILL resume to the same bytes --------------------------------
SWEEP = ["--robots", "dubins", "--controllers", "nominal", "spfm", "--densities", "6",
         "--seeds", "2", "--episodes", "1", "--workers", "1", "--no-progress"]


@pytest.fixture(scope="module")
def uninterrupted(tmp_path_factory):
    root = tmp_path_factory.mktemp("fresh")
    density_study.main(density_study.parse_args(SWEEP + ["--root", str(root)]))
    return (root / "default" / "episodes.csv").read_bytes()


def kill_at(mode: str, n: int, root: Path) -> None:
    out = subprocess.run([sys.executable, str(DRIVER), mode, str(n), "experiments.density_study",
                          *SWEEP, "--root", str(root)], cwd=REPO, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == -signal.SIGKILL, out.stderr[-2000:]


@pytest.mark.parametrize("mode, n", [("episode-step", 40), ("job-write", 2), ("summary", 1),
                                     ("final-rename", 1)])
def test_a_sweep_killed_with_sigkill_resumes_to_byte_identical_rows(mode, n, tmp_path, uninterrupted):
    root = tmp_path / "killed"
    if mode == "final-rename":  # a previous run is there to lose
        density_study.main(density_study.parse_args(SWEEP + ["--root", str(root)]))
        previous = (root / "default" / "episodes.csv").read_bytes()
        kill_at(mode, n, root)
        assert not (root / "default").exists()  # killed between the two renames
        StagedRun(root / "default", "--name").recover()  # what any later run does first
        assert (root / "default" / "episodes.csv").read_bytes() == previous
    else:
        kill_at(mode, n, root)
        assert not (root / "default").exists()
        for p in (root / "jobs").glob("*.json"):  # every job file on disk is whole
            json.loads(p.read_text())
    density_study.main(density_study.parse_args(SWEEP + ["--root", str(root)]))
    assert (root / "default" / "episodes.csv").read_bytes() == uninterrupted
    assert [p.name for p in root.iterdir() if p.name.startswith(".")] == []
    assert not list((root / "jobs").glob("*.tmp")), "a killed writer's temporary is removed"


def test_a_corrupt_or_foreign_job_file_is_not_trusted(tmp_path, capsys):
    jobs = [SweepJob(ScenarioSpec("dubins", 6, arena="crossing", time_limit=3.0),
                     ControllerSpec("nominal"), s, 1) for s in (0, 1)]
    store = JobStore(tmp_path)
    rows = run_sweep(jobs, store, workers=1, progress=False)
    a, b = store.path(jobs[0]), store.path(jobs[1])
    a.write_text(a.read_text()[:-40])  # truncated
    d = json.loads(b.read_text())
    d["rows"][0]["success"] = not d["rows"][0]["success"]  # edited
    b.write_text(json.dumps(d))
    assert store.load(jobs[0]) is None and store.load(jobs[1]) is None
    err = capsys.readouterr().err
    assert "unreadable" in err and "do not match their stored sha256" in err
    other = tmp_path / "other.json"
    os.replace(store.path(jobs[0]), other)
    assert json.dumps(run_sweep(jobs, store, workers=1, progress=False)) == json.dumps(rows)
    b.write_text(a.read_text())  # job 0's file under job 1's name
    assert store.load(jobs[1]) is None and "is not the job's" in capsys.readouterr().err


# -- 5. a full disk is a clear error that loses nothing ------------------------------------
def test_a_full_disk_fails_clearly_and_keeps_every_earlier_result(tmp_path, monkeypatch):
    root = tmp_path / "study"
    density_study.main(density_study.parse_args(SWEEP + ["--root", str(root)]))
    before = {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}
    import sncbf_mj.common.io as io_mod
    real_fdopen = os.fdopen

    class FullDisk:
        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def write(self, data):
            self.f.write(data[: len(data) // 2])
            raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(io_mod.os, "fdopen", lambda fd, mode: FullDisk(real_fdopen(fd, mode)))
    more = [a if a != "1" or SWEEP[i - 1] != "--episodes" else "2" for i, a in enumerate(SWEEP)]
    with pytest.raises(OSError, match=r"cannot write .*jobs.*\.json: No space left on device "
                                      r"\(free space or choose another output folder"):
        density_study.main(density_study.parse_args(more + ["--root", str(root)]))
    monkeypatch.undo()
    after = {p: p.read_bytes() for p in root.rglob("*") if p.is_file()}
    assert after == before, "no earlier result lost, changed or half-written beside them"
    # on the command line it is one line and exit status 1
    from sncbf_mj.common.cli import run_command

    def full(*_):
        raise OSError(errno.ENOSPC, "cannot write x.json: No space left on device (free space ...)")
    with pytest.raises(SystemExit) as e:
        run_command(full)
    assert str(e.value.code).startswith("error: cannot write x.json")


# -- 6. a Ray worker killed mid-sweep: the job runs again, the rows are the same -----------
def _kill_one_ray_worker(stop: threading.Event, killed: list) -> None:
    """SIGKILL the first process found running a sweep job (its title is ray::<task>)."""
    while not stop.is_set() and not killed:
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                cmd = Path(f"/proc/{pid}/cmdline").read_bytes()
            except OSError:
                continue
            if cmd.startswith(b"ray::run_sweep_job"):
                os.kill(int(pid), signal.SIGKILL)
                killed.append(int(pid))
                return
        time.sleep(0.02)


def test_a_ray_worker_killed_mid_sweep_is_retried_to_the_same_rows(tmp_path):
    jobs = [SweepJob(ScenarioSpec("dubins", 6, arena="crossing", time_limit=6.0),
                     density_study.controller_spec("spfm", "dubins"), s, 2) for s in (0, 1)]
    local = run_sweep(jobs, JobStore(tmp_path / "local"), "local", workers=1, progress=False)
    stop, killed = threading.Event(), []
    killer = threading.Thread(target=_kill_one_ray_worker, args=(stop, killed), daemon=True)
    killer.start()
    try:
        rows = run_sweep(jobs, JobStore(tmp_path / "ray"), "ray", workers=2, progress=False)
    finally:
        stop.set()
        killer.join()
    assert killed, "a worker should have been killed mid-job"
    assert json.dumps(rows) == json.dumps(local)


# -- 5. RL training killed with SIGKILL carries on from its last commit ----------------------
PPO_RUN = ["--robot", "single_integrator", "--arena", "room", "--pedestrians", "2",
           "--timesteps", "1024", "--warmup-timesteps", "0", "--envs", "1", "--no-subprocess",
           "--n-steps", "128", "--batch-size", "64", "--save-every", "128", "--eval-seeds", "0",
           "--no-progress"]


@pytest.mark.parametrize("mode, n", [("state-commit", 3), ("episode-step", 500)])
def test_ppo_killed_with_sigkill_resumes_from_its_last_commit(mode, n, tmp_path):
    from sncbf_mj.training.ppo import read_monitor
    from sncbf_mj.training.resumable import RunState
    run = tmp_path / "run"
    args = PPO_RUN + ["--run-dir", str(run), "--out", str(tmp_path / "p.zip")]
    out = subprocess.run([sys.executable, str(DRIVER), mode, str(n), "experiments.train_ppo",
                          *args], cwd=REPO, capture_output=True, text=True, timeout=300)
    assert out.returncode == -signal.SIGKILL, out.stderr[-2000:]
    assert not run.exists() and not (tmp_path / "p.zip").exists()  # nothing half-published
    state = RunState(tmp_path / "run.state")
    committed = state.load()["timesteps"]
    assert 0 < committed < 1024
    assert read_monitor(state.folder)[-1]["timesteps"] <= committed  # cut back to the commit
    from experiments import train_ppo
    report = train_ppo.main(["--resume", str(run), "--eval-seeds", "0", "--no-progress",
                             "--out", str(tmp_path / "p.zip")])
    assert report["complete"] and report["timesteps"] == 1024 and report["segments"] == 2
    assert json.loads((run / "report.json").read_text())["timesteps"] == 1024
    files = sorted(p.name for p in state.folder.iterdir() if "monitor" not in p.name)
    assert len(files) == 3 and "progress.json" in files  # one committed version, no leftovers
