"""Train DQN in the highway scenario: `python -m experiments.train_highway_dqn --vehicles 6`.

Writes checkpoints/dqn_highway_v{N}.zip (SB3 zip + provenance + learning curve).
"""
from __future__ import annotations

import argparse
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from sncbf_mj.common.paths import CHECKPOINTS  # noqa: E402
from sncbf_mj.training.highway_dqn import DQNTrainingConfig, save_dqn, train_dqn  # noqa: E402
from sncbf_mj.common.cli import run_command  # noqa: E402


def dqn_path(vehicles: int):
    return CHECKPOINTS / f"dqn_highway_v{vehicles}.zip"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--vehicles", type=int, default=6)
    p.add_argument("--timesteps", type=int, default=DQNTrainingConfig.timesteps)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=None, help="checkpoint path (default checkpoints/dqn_highway_v{N}.zip)")
    a = p.parse_args(argv)
    cfg = DQNTrainingConfig(vehicles=a.vehicles, timesteps=a.timesteps, seed=a.seed)
    model, report = train_dqn(cfg, progress=True)
    out = save_dqn(a.out or dqn_path(a.vehicles), model, report)
    curve = report["curve"]
    last = curve[-50:]
    print(f"wrote {out}: {cfg.timesteps} steps in {report['seconds']:.0f} s; last {len(last)} "
          f"episodes: collision {sum(r['collision'] for r in last) / max(1, len(last)):.2f}")


if __name__ == "__main__":
    run_command(main)