"""Sweep scaling: the same sub-grid with 1 and 2 workers, on both executors.

    python -m benchmarks.sweep_scaling [--episodes 3]

The sub-grid is the density study's (dubins and car; 6, 12 and 30 pedestrians; SN-CBF
and S-PFM; 2 seeds x 8 episodes: 24 jobs of a few seconds each), run four times in one process, each into a fresh
job store: local pool with 1 worker, local with 2, Ray with 1 CPU, Ray with 2. Speed-up
= wall(1 worker) / wall(2 workers) on the same executor (goal: >= 1.8 on both), and the
rows of all four runs must be identical. It also prints what the full grid would take
on N cores by the same measure (the density study's estimate: the cost per episode
measured by earlier runs in results/density_study/jobs, else its rough model). Writes results/sweep_scaling.json.
"""
from __future__ import annotations

import argparse
import json
import tempfile
import time
from pathlib import Path

import sncbf_mj  # noqa: F401
from experiments import density_study
from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import RESULTS_DIR
from sncbf_mj.evaluation.sweep import JobStore, run_sweep


def timed_sweep(jobs, executor: str, workers: int) -> tuple[float, list[dict]]:
    with tempfile.TemporaryDirectory() as d:
        t = time.perf_counter()
        rows = run_sweep(jobs, JobStore(Path(d)), executor, workers, progress=False)
        return time.perf_counter() - t, rows


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--episodes", type=int, default=8)
    p.add_argument("--seed", type=int, default=0, help="first evaluation seed of the sub-grid")
    p.add_argument("--out", default=str(RESULTS_DIR / "sweep_scaling.json"))
    args = p.parse_args(argv)
    grid = density_study.Args(robots=("dubins", "car"), densities=(6, 12, 30),
                              controllers=("sncbf", "spfm"), seed=args.seed, seeds=2,
                              episodes=args.episodes)
    jobs = density_study.build_jobs(grid)
    walls, rows = {}, {}
    for executor in ("local", "ray"):
        for workers in (1, 2):
            walls[(executor, workers)], rows[(executor, workers)] = timed_sweep(jobs, executor, workers)
            print(f"{executor:>5} {workers} worker(s): {walls[(executor, workers)]:7.1f} s")
    same = len({json.dumps(r) for r in rows.values()}) == 1
    speedup = {e: walls[(e, 1)] / walls[(e, 2)] for e in ("local", "ray")}
    full = density_study.Args(full=True).resolved()
    full_jobs = density_study.build_jobs(full)
    store = JobStore(RESULTS_DIR / "density_study" / "jobs")  # costs measured by earlier runs
    full_one_core = density_study.estimate_seconds(full, full_jobs, store) * full.workers
    for e, s in speedup.items():
        print(f"{e}: speed-up with 2 workers {s:.2f}x (goal >= 1.8)")
    print(f"rows identical on all four runs: {same}")
    print(f"full grid ({len(full_jobs)} jobs): about {full_one_core / 3600:.1f} h on one core, "
          f"{full_one_core / 2 / 3600:.1f} h on this machine's 2, "
          + ", ".join(f"{full_one_core / n / 3600:.2f} h on {n}" for n in (16, 64, 256))
          + " cores (perfect scaling; the densest jobs bound it from below)")
    result = {"benchmark": "sweep_scaling", "git": git_hash(), "jobs": len(jobs),
              "episodes": sum(j.episodes for j in jobs),
              "wall_s": {f"{e}_{w}": t for (e, w), t in walls.items()},
              "speedup_2_workers": speedup, "rows_identical": same,
              "full_grid_jobs": len(full_jobs), "full_grid_one_core_s": full_one_core,
              "goal": "speed-up >= 1.8 with 2 workers on both executors"}
    write_json_atomic(args.out, result)
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
