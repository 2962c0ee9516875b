"""Batched learned-dynamics prediction on one core: 1, 64, 256 and 1024 candidates.

    python -m benchmarks.dynamics_predict [--robot car] [--checkpoint PATH]

Times `DynamicsModel.predict(state, actions)` (one state broadcast over B candidate
actions, as the sampling controller calls it) with torch.set_num_threads(1), and, in
the same run, one bare matmul of the first layer as a baseline for the ratio.
"""
from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import sncbf_mj  # noqa: F401
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.robots import make_robot


def timeit(fn, reps: int) -> tuple[float, float]:
    for _ in range(10):
        fn()
    times = []
    for _ in range(reps):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times)), float(np.percentile(times, 99))


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="car")
    p.add_argument("--checkpoint", default="")
    p.add_argument("--reps", type=int, default=300)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(RESULTS_DIR / "dynamics_predict.json"))
    args = p.parse_args(argv)
    torch.set_num_threads(1)
    gen = torch.Generator().manual_seed(args.seed)
    ckpt = args.checkpoint or REPO_DIR / "checkpoints" / f"dynamics_{args.robot}.pt"
    try:
        model, _ = load_dynamics(ckpt, robot=args.robot)
        source = str(ckpt)
    except ValueError:
        r = make_robot(args.robot)
        model, source = DynamicsModel(r.state_dim, r.action_dim).eval(), "untrained (no checkpoint)"
    robot = make_robot(args.robot)
    state = torch.zeros(robot.state_dim)
    lo, hi = torch.tensor(robot.action_low).float(), torch.tensor(robot.action_high).float()
    rows = []
    first = model.net[0]
    for b in (1, 64, 256, 1024):
        actions = lo + (hi - lo) * torch.rand(b, robot.action_dim, generator=gen)
        x = torch.randn(b, first.in_features, generator=gen)
        with torch.no_grad():
            p50, p99 = timeit(lambda: model.predict(state, actions), args.reps)
            m50, _ = timeit(lambda: first(x), args.reps)
        rows.append({"candidates": b, "predict_p50_ms": 1e3 * p50, "predict_p99_ms": 1e3 * p99,
                     "first_layer_p50_ms": 1e3 * m50, "ratio_to_first_layer": p50 / m50})
    print(f"model: {source}")
    print(f"{'B':>5} {'p50 ms':>8} {'p99 ms':>8} {'layer0 ms':>9} {'ratio':>6}")
    for r in rows:
        print(f"{r['candidates']:5d} {r['predict_p50_ms']:8.3f} {r['predict_p99_ms']:8.3f} "
              f"{r['first_layer_p50_ms']:9.4f} {r['ratio_to_first_layer']:6.1f}")
    result = {"benchmark": "dynamics_predict", "robot": args.robot, "model": source,
              "threads": 1, "git": git_hash(), "rows": rows}
    write_json_atomic(args.out, result)
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
