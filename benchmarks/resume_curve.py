"""Does a killed and resumed PPO run learn like an uninterrupted one?

    python -m benchmarks.resume_curve [--timesteps 40000] [--kills 3] [--seeds 3]

Trains the same small PPO run (the single integrator among 2 pedestrians in the room,
training.ppo) uninterrupted with seeds 0..seeds-1, and once more with seed 0 SIGKILLed at
`kills` random moments (tests/fault_driver.py, mid-episode) and resumed each time with
`--resume`. Compares the success rate of the last quarter of training episodes: the
interrupted run's distance from seed 0's uninterrupted run against the spread between
uninterrupted seeds (seeding noise). Prints the figures; writes results/resume_curve.json.
"""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.common.validation import check_int

DRIVER = REPO_DIR / "tests" / "fault_driver.py"


@dataclass(frozen=True)
class Args:
    timesteps: int = 40_000
    kills: int = 3
    seeds: int = 3
    """Uninterrupted seeds 0..seeds-1 (the seeding noise)."""
    seed: int = 0
    """Draws the kill moments."""
    out: str = str(RESULTS_DIR / "resume_curve.json")

    def __post_init__(self):
        check_int("--timesteps", self.timesteps, low=1024)
        check_int("--kills", self.kills, low=1)
        check_int("--seeds", self.seeds, low=2)


def run_args(a: Args, seed: int, run: Path) -> list[str]:
    return ["--robot", "single_integrator", "--arena", "room", "--pedestrians", "2",
            "--timesteps", str(a.timesteps), "--warmup-timesteps", "0", "--envs", "2",
            "--no-subprocess", "--n-steps", "256", "--batch-size", "128", "--save-every", "512",
            "--eval-seeds", "0", "--no-progress", "--seed", str(seed), "--run-dir", str(run),
            "--out", str(run) + ".zip"]


def late_success(run: Path) -> tuple[float, int]:
    """Success rate of the last quarter of training episodes, and how many there were."""
    from sncbf_mj.training.ppo import read_monitor
    rows = read_monitor(run)
    tail = rows[int(0.75 * len(rows)):]
    return float(np.mean([r["is_success"] for r in tail])), len(tail)


def main(a: Args) -> dict:
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    py = [sys.executable]
    rng = np.random.default_rng(a.seed)
    out = {"args": asdict(a), "git": git_hash()}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        plain = {}
        for s in range(a.seeds):
            run = tmp / f"plain_s{s}"
            subprocess.run(py + ["-m", "experiments.train_ppo", *run_args(a, s, run)], cwd=REPO_DIR,
                           env=env, check=True, capture_output=True)
            plain[s] = late_success(run)
            print(f"uninterrupted seed {s}: late success {plain[s][0]:.3f} ({plain[s][1]} episodes)")
        run = tmp / "killed_s0"
        # kill moments: environment steps of each (re)started segment, after a first commit
        moments = sorted(rng.integers(1_000, a.timesteps // (2 * a.kills), size=a.kills))
        killed = 0
        for i, n in enumerate(moments):
            argv = run_args(a, 0, run) if i == 0 else ["--resume", str(run), "--eval-seeds", "0",
                                                       "--no-progress", "--out", str(run) + ".zip"]
            r = subprocess.run(py + [str(DRIVER), "episode-step", str(int(n)), "experiments.train_ppo",
                                     *argv], cwd=REPO_DIR, env=env, capture_output=True, text=True)
            if r.returncode != -signal.SIGKILL:
                raise RuntimeError(f"segment {i} was not killed: {r.stderr[-1500:]}")
            killed += 1
        subprocess.run(py + ["-m", "experiments.train_ppo", "--resume", str(run), "--eval-seeds", "0",
                             "--no-progress", "--out", str(run) + ".zip"], cwd=REPO_DIR, env=env,
                       check=True, capture_output=True)
        resumed = late_success(run)
        print(f"seed 0 killed {killed} times and resumed: late success {resumed[0]:.3f} "
              f"({resumed[1]} episodes)")
        rates = [v[0] for v in plain.values()]
        spread = float(max(rates) - min(rates))
        gap = abs(resumed[0] - plain[0][0])
        out |= {"uninterrupted": {str(s): {"late_success": v[0], "episodes": v[1]}
                                  for s, v in plain.items()},
                "resumed_seed0": {"late_success": resumed[0], "episodes": resumed[1],
                                  "kills": killed, "kill_steps": [int(m) for m in moments]},
                "gap_to_seed0": gap, "seed_spread": spread,
                "within_seeding_noise": bool(gap <= max(spread, 1e-9))}
    print(f"gap to seed 0: {gap:.3f}; spread over uninterrupted seeds: {spread:.3f} -> "
          f"{'within' if out['within_seeding_noise'] else 'outside'} seeding noise")
    write_json_atomic(a.out, out)
    return out


if __name__ == "__main__":
    run_command(main, parse_dataclass(Args, None, __doc__))
