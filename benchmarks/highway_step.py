"""One highway decision step (1 s of simulated time) here against highway-env 1.12's
highway-v0 at the same vehicle count, side by side in one process.

    python -m benchmarks.highway_step [--decisions 40] [--out results/highway_step.json]

Both run IDLE; ours is MuJoCo physics (the full-size car, 0.01 s steps) with IDM/MOBIL
traffic every 0.1 s; highway-env's is its kinematic simulation at 15 Hz. Each count
runs a few episodes of each, alternating, and reports the median ms per decision and
the ratio (target: >= 10x faster at 36 vehicles). Episodes that end early (a crash)
are restarted, so every timed step is a full decision.
"""
from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from sncbf_mj.common.io import git_hash, write_json_atomic  # noqa: E402
from sncbf_mj.common.paths import RESULTS_DIR  # noqa: E402
from sncbf_mj.scenarios.highway import VEHICLE_COUNTS, HighwayConfig, HighwayEnv  # noqa: E402
from sncbf_mj.scenarios.meta_actions import IDLE  # noqa: E402


def time_ours(n: int, decisions: int, seed: int) -> list[float]:
    env = HighwayEnv(HighwayConfig(vehicles=n))
    env.reset(seed=seed)
    out = []
    for _ in range(decisions):
        t = time.perf_counter()
        _, info = env.step(IDLE)
        out.append(time.perf_counter() - t)
        if info.done:
            env.reset(seed=seed + len(out))
    return out


def time_highway_env(n: int, decisions: int, seed: int) -> list[float]:
    import gymnasium as gym
    import highway_env  # noqa: F401  (registers highway-v0)
    env = gym.make("highway-v0", config={"vehicles_count": n})
    env.reset(seed=seed)
    out = []
    for _ in range(decisions):
        t = time.perf_counter()
        _, _, term, trunc, _ = env.step(1)
        out.append(time.perf_counter() - t)
        if term or trunc:
            env.reset(seed=seed + len(out))
    env.close()
    return out


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--counts", type=int, nargs="+", default=list(VEHICLE_COUNTS))
    p.add_argument("--decisions", type=int, default=40)
    p.add_argument("--rounds", type=int, default=3)
    p.add_argument("--out", default=str(RESULTS_DIR / "highway_step.json"))
    a = p.parse_args(argv)
    rows = []
    for n in a.counts:
        ours, theirs = [], []
        for r in range(a.rounds):  # alternate, so drifts in machine load hit both
            ours += time_ours(n, a.decisions, r)
            theirs += time_highway_env(n, a.decisions, r)
        mo, mt = 1e3 * float(np.median(ours)), 1e3 * float(np.median(theirs))
        rows.append({"vehicles": n, "ours_ms": mo, "highway_env_ms": mt, "speedup": mt / mo,
                     "decisions": len(ours)})
        print(f"{n:3d} vehicles: ours {mo:6.2f} ms, highway-env {mt:6.2f} ms per decision: {mt / mo:5.1f}x")
    write_json_atomic(a.out, {"rows": rows, "git": git_hash(), "target": ">= 10x at 36 vehicles"})
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
