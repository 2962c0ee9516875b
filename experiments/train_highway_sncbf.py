"""Train the highway's learned dynamics and SN-CBF among 6 vehicles.

    python -m experiments.train_highway_sncbf [--episodes 400] [--seed 0] [--out PATH]

Writes checkpoints/sncbf_highway_v6.pt (both networks and the training report, in one
file written atomically); other draws take --seed and --out (the shipped draws are
sncbf_highway_v6_s<seed>.pt). The training itself is training.highway_sncbf.
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

from sncbf_mj.common.cli import parse_dataclass, run_command  # noqa: E402
from sncbf_mj.common.paths import CHECKPOINTS  # noqa: E402
from sncbf_mj.common.validation import check_int  # noqa: E402
from sncbf_mj.models.highway_checkpoint import save_highway  # noqa: E402
from sncbf_mj.training.highway_data import HighwayDataConfig  # noqa: E402
from sncbf_mj.training.highway_sncbf import HighwayTrainConfig, train_highway_sncbf  # noqa: E402
from sncbf_mj.training.losses import LossConfig  # noqa: E402

SNCBF_PATH = CHECKPOINTS / "sncbf_highway_v6.pt"


@dataclass(frozen=True)
class Args:
    episodes: int = 400
    """Data episodes of the exploratory policy among 6 vehicles (the shipped draws' 400)."""
    seed: int = 0
    """The training draw: data, dynamics and barrier randomness."""
    refine_horizon: int = HighwayTrainConfig.refine_horizon
    """Decisions each refinement check simulates."""
    candidates: int = HighwayTrainConfig().train.refine_candidates
    """Lowest-B safe pairs checked per refinement round."""
    pre_contact: int = HighwayTrainConfig.pre_contact
    """Also check the pairs of this many decisions before each contact."""
    sensing_radius: float = HighwayDataConfig.sensing_radius
    """[m] vehicles within this distance give pairs (and are the barrier's to score)."""
    traffic_speed_range: tuple[float, float] = HighwayDataConfig.traffic_speed_range
    """[m/s] the training traffic's initial and target speeds (the deployment's are
    TrafficConfig.speed_range)."""
    kappa: float = HighwayTrainConfig().loss.kappa
    """[1/s] the CBF term's kappa: over the 1 s decision it asks B(x') >= (1 - kappa) B(x)."""
    doomed_queries: bool = HighwayTrainConfig.doomed_queries
    """Refinement adds each doomed action's predicted next state to D_u."""
    onpolicy_episodes: int = HighwayTrainConfig.onpolicy_episodes
    """Per refinement round, episodes of the current SN-CBF controller whose pairs join
    the data (0: off, the paper's procedure)."""
    out: str = ""
    """Checkpoint path (default checkpoints/sncbf_highway_v6.pt)."""

    def __post_init__(self):
        for name in ("episodes", "refine_horizon", "candidates"):
            check_int(f"--{name.replace('_', '-')}", getattr(self, name), low=1)
        check_int("--pre-contact", self.pre_contact, low=0)
        check_int("--onpolicy-episodes", self.onpolicy_episodes, low=0)
        HighwayDataConfig(sensing_radius=self.sensing_radius,
                          traffic_speed_range=self.traffic_speed_range)  # refuses bad values
        LossConfig(kappa=self.kappa)
        check_int("--seed", self.seed, low=0)


def main(a: Args) -> dict:
    base = HighwayTrainConfig()
    data = HighwayDataConfig(episodes=a.episodes, sensing_radius=a.sensing_radius,
                             traffic_speed_range=a.traffic_speed_range)
    cfg = HighwayTrainConfig(data=data, seed=a.seed, refine_horizon=a.refine_horizon,
                             pre_contact=a.pre_contact, doomed_queries=a.doomed_queries,
                             onpolicy_episodes=a.onpolicy_episodes,
                             loss=dataclasses.replace(base.loss, kappa=a.kappa),
                             train=dataclasses.replace(base.train, refine_candidates=a.candidates))
    dyn, barrier, report = train_highway_sncbf(cfg)
    out = save_highway(a.out or SNCBF_PATH, dyn, barrier, report)
    print(f"wrote {out} in {report['seconds']:.0f} s: data {report['data']}, dynamics "
          f"{report['dynamics']['position_error_m']}, quality {report['quality']}")
    return report


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())
