"""Train the highway's learned dynamics and SN-CBF among 6 vehicles:
`python -m experiments.train_highway_sncbf [--episodes 400] [--seed 0]`.

Writes checkpoints/sncbf_highway_v6.pt (both networks, the training report).
"""
from __future__ import annotations

import argparse
import dataclasses
import os

os.environ.setdefault("MUJOCO_GL", "egl")

from sncbf_mj.common.paths import CHECKPOINTS  # noqa: E402
from sncbf_mj.training.highway_data import HighwayDataConfig  # noqa: E402
from sncbf_mj.models.highway_checkpoint import save_highway  # noqa: E402
from sncbf_mj.training.highway_sncbf import HighwayTrainConfig, train_highway_sncbf  # noqa: E402
from sncbf_mj.common.cli import run_command  # noqa: E402

SNCBF_PATH = CHECKPOINTS / "sncbf_highway_v6.pt"


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__)
    p.add_argument("--episodes", type=int, default=400)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--refine-horizon", type=int, default=HighwayTrainConfig.refine_horizon,
                   help="decisions each refinement check simulates")
    p.add_argument("--candidates", type=int, default=HighwayTrainConfig().train.refine_candidates,
                   help="lowest-B safe pairs checked per refinement round")
    p.add_argument("--pre-contact", type=int, default=HighwayTrainConfig.pre_contact,
                   help="also check the pairs of this many decisions before each contact")
    p.add_argument("--out", default=None, help=f"checkpoint path (default {SNCBF_PATH})")
    a = p.parse_args(argv)
    base = HighwayTrainConfig()
    cfg = HighwayTrainConfig(data=HighwayDataConfig(episodes=a.episodes), seed=a.seed,
                             refine_horizon=a.refine_horizon, pre_contact=a.pre_contact,
                             train=dataclasses.replace(base.train, refine_candidates=a.candidates))
    dyn, barrier, report = train_highway_sncbf(cfg)
    out = save_highway(a.out or SNCBF_PATH, dyn, barrier, report)
    print(f"wrote {out} in {report['seconds']:.0f} s: data {report['data']}, dynamics "
          f"{report['dynamics']['position_error_m']}, quality {report['quality']}")


if __name__ == "__main__":
    run_command(main)