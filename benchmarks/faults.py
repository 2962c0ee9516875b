"""Fault injection at scale: SIGKILL at random moments, a real full disk.

    python -m benchmarks.faults [--kills 20] [--training-kills 3] [--seed 0]

1. Sweep: a small density-study grid runs once uninterrupted (timed: T). Then, `--kills`
   times, the same grid starts afresh in its own folder and is SIGKILLed at a moment
   drawn uniformly in (0, T + start-up); it is run again (resume) to completion, and
   its episodes.csv must equal the uninterrupted one byte for byte. Each kill records
   what it hit: how many job files were done, and whether a temporary file (a write in
   flight) or a staging folder was left.
2. Training: a tiny `train_sncbf` run is SIGKILLed at `--training-kills` random moments
   in a row (each kill resumes the last), then resumed to the end; the checkpoint's
   weights digest must equal an uninterrupted run's (its loader verifies the digest).
3. Full disk: a finished study is copied onto a small tmpfs (needs root and mount;
   reported as not run otherwise), the disk is filled, and a larger study is started
   there: it must exit with status 1 and a one-line error naming the file, and every
   earlier file must keep its bytes.

Writes results/faults.json. The short, deterministic versions of these checks are in
tests/test_faults.py.
"""
from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR

SWEEP = ["--robots", "dubins", "--controllers", "nominal", "spfm", "--densities", "6", "30",
         "--seeds", "2", "--episodes", "2", "--workers", "1", "--no-progress"]
TRAIN = ["--robot", "car", "--pedestrians", "2", "--episodes", "4", "--epochs", "2",
         "--refine-rounds", "2", "--refine-epochs", "1", "--onpolicy-episodes", "1", "--no-progress"]


def command(module: str, args: list[str], **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", module, *args], cwd=REPO_DIR,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, **kw)


def run_to_end(module: str, args: list[str]) -> float:
    t = time.perf_counter()
    p = command(module, args)
    _, err = p.communicate()
    if p.returncode != 0:
        raise RuntimeError(f"{module} {' '.join(args)} failed:\n{err[-2000:]}")
    return time.perf_counter() - t


def kill_after(module: str, args: list[str], delay: float) -> bool:
    """Start the command, SIGKILL it after `delay` s; False if it finished first."""
    p = command(module, args)
    try:
        p.communicate(timeout=delay)
        return False
    except subprocess.TimeoutExpired:
        p.send_signal(signal.SIGKILL)
        p.communicate()
        return True


def sweep_kills(work: Path, kills: int, rng: np.random.Generator) -> dict:
    fresh = work / "fresh"
    total = run_to_end("experiments.density_study", SWEEP + ["--root", str(fresh)])
    reference = (fresh / "default" / "episodes.csv").read_bytes()
    n_jobs = len(list((fresh / "jobs").glob("*.json")))
    out = []
    for k in range(kills):
        root = work / f"kill{k}"
        delay = float(rng.uniform(0.0, total))
        killed = kill_after("experiments.density_study", SWEEP + ["--root", str(root)], delay)
        jobs = root / "jobs"
        hit = {"delay_s": delay, "killed": killed,
               "jobs_done": len(list(jobs.glob("*.json"))) if jobs.is_dir() else 0,
               "temporaries_left": len(list(jobs.glob("*.tmp"))) if jobs.is_dir() else 0,
               "staging_left": len(list(root.glob(".default.staging-*"))) if root.is_dir() else 0,
               "run_folder_existed": (root / "default").is_dir()}
        run_to_end("experiments.density_study", SWEEP + ["--root", str(root)])
        hit["identical"] = (root / "default" / "episodes.csv").read_bytes() == reference
        hit["hidden_left_after_resume"] = len([p for p in root.iterdir() if p.name.startswith(".")])
        out.append(hit)
        print(f"sweep kill {k + 1:2d}/{kills}: at {delay:5.1f} s, {hit['jobs_done']}/{n_jobs} jobs "
              f"done, {hit['temporaries_left']} temporaries, staging {hit['staging_left']}: "
              f"resumed {'identical' if hit['identical'] else 'DIFFERENT'}", flush=True)
        shutil.rmtree(root)
    return {"uninterrupted_s": total, "jobs": n_jobs, "kills": out,
            "all_identical": all(h["identical"] for h in out)}


def weights_digest(path: Path) -> str:
    import torch
    from sncbf_mj.models.barrier_checkpoint import load_sncbf
    load_sncbf(path, robot="car", history_len=8)  # verifies the stored digest
    return torch.load(path, map_location="cpu", weights_only=False)["weights_sha256"]


def training_kills(work: Path, kills: int, rng: np.random.Generator) -> dict:
    a = ["--out", str(work / "a.pt"), "--run-dir", str(work / "run_a")]
    total = run_to_end("experiments.train_sncbf", TRAIN + a)
    b = ["--out", str(work / "b.pt"), "--run-dir", str(work / "run_b")]
    delays = []
    for k in range(kills):
        delay = float(rng.uniform(0.3 * total, total))
        killed = kill_after("experiments.train_sncbf", TRAIN + b + (["--resume"] if k else []), delay)
        delays.append({"delay_s": delay, "killed": killed})
        print(f"training kill {k + 1}/{kills} at {delay:.1f} s: {'killed' if killed else 'finished first'}",
              flush=True)
    run_to_end("experiments.train_sncbf", TRAIN + b + ["--resume"])
    same = weights_digest(work / "a.pt") == weights_digest(work / "b.pt")
    print(f"training: resumed checkpoint {'identical' if same else 'DIFFERENT'} to the uninterrupted one")
    return {"uninterrupted_s": total, "kills": delays, "identical_weights": same}


def tree_digest(root: Path) -> dict:
    return {str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(root.rglob("*")) if p.is_file()}


def full_disk(work: Path) -> dict:
    mount = work / "tmpfs"
    mount.mkdir()
    try:
        subprocess.run(["mount", "-t", "tmpfs", "-o", "size=4m", "tmpfs", str(mount)],
                       check=True, capture_output=True)
    except (OSError, subprocess.CalledProcessError) as exc:
        return {"run": False, "why": f"cannot mount a tmpfs here ({exc})"}
    try:
        small = [a if a != "2" or SWEEP[i - 1] != "--episodes" else "1" for i, a in enumerate(SWEEP)]
        run_to_end("experiments.density_study", small + ["--root", str(mount / "study")])
        before = tree_digest(mount / "study")
        with open(mount / "filler", "wb") as f:  # fill the disk
            try:
                while True:
                    f.write(b"\0" * 65536)
            except OSError:
                pass
        p = command("experiments.density_study", SWEEP + ["--root", str(mount / "study")])
        _, err = p.communicate()
        after = tree_digest(mount / "study")
        last = err.strip().splitlines()[-1] if err.strip() else ""
        result = {"run": True, "exit_status": p.returncode, "last_line": last,
                  "one_line_error": p.returncode == 1 and "Traceback" not in err,
                  "earlier_files_intact": before == after, "files_checked": len(before)}
        print(f"full disk: exit {p.returncode}, {last!r}, earlier files intact: "
              f"{result['earlier_files_intact']} ({len(before)} files)")
        return result
    finally:
        subprocess.run(["umount", str(mount)], capture_output=True)


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--kills", type=int, default=20, help="random SIGKILLs of the sweep")
    p.add_argument("--training-kills", type=int, default=3, help="random SIGKILLs of training")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(RESULTS_DIR / "faults.json"))
    a = p.parse_args(argv)
    if a.kills < 0 or a.training_kills < 0:
        p.error("--kills and --training-kills must be >= 0")
    rng = np.random.default_rng(a.seed)
    os.environ.setdefault("MUJOCO_GL", "egl")
    with tempfile.TemporaryDirectory(prefix="sncbf-faults-") as tmp:
        work = Path(tmp)
        (work / "sweep").mkdir()
        (work / "train").mkdir()
        result = {"benchmark": "faults", "git": git_hash(), "seed": a.seed,
                  "sweep": sweep_kills(work / "sweep", a.kills, rng),
                  "training": training_kills(work / "train", a.training_kills, rng),
                  "full_disk": full_disk(work)}
    write_json_atomic(a.out, result)
    print(f"wrote {a.out}")
    return result


if __name__ == "__main__":
    main()
