"""Wall time of SN-CBF training (both phases) at the default settings, on this machine.

    python -m benchmarks.train_sncbf [--robot car] [--pedestrians 6] [--seed 0]

Runs `experiments.train_sncbf` with its defaults into a temporary folder and reports
the data, phase 1 and phase 2 times. Goal: both phases in 30 minutes or less for the car.
"""
from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import sncbf_mj  # noqa: F401
from experiments import train_sncbf
from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import RESULTS_DIR


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robot", default="car")
    p.add_argument("--pedestrians", type=int, default=6)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(RESULTS_DIR / "train_sncbf_time.json"))
    args = p.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        report = train_sncbf.main(train_sncbf.Args(
            robot=args.robot, pedestrians=args.pedestrians, seed=args.seed,
            out=str(Path(tmp) / "b.pt"), run_dir=str(Path(tmp) / "run"), progress=False))
    t = report["timing_s"]
    print(f"data {t['data_s']:.0f} s, phase 1 {t['phase1_s']:.0f} s, phase 2 {t['phase2_s']:.0f} s, "
          f"total {report['wall_s']:.0f} s (goal <= 1800 s)")
    result = {"benchmark": "train_sncbf", "git": git_hash(), "robot": args.robot,
              "pedestrians": args.pedestrians, "seed": args.seed, "timing_s": t,
              "wall_s": report["wall_s"], "refinement_rounds": len(report["refinement"])}
    write_json_atomic(args.out, result)
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
