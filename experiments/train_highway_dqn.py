"""Train DQN in the highway scenario, resumably.

    python -m experiments.train_highway_dqn --vehicles 6 [--timesteps 200000] [--minutes 55]
    python -m experiments.train_highway_dqn --resume v6_s0 [--minutes 55] [--timesteps N]

Writes checkpoints/dqn_highway_v{N}.zip (SB3 zip + provenance + the learning curve and,
with --eval-every, the greedy policy's evaluation curve). Training saves its state (the
model with its optimiser, the replay buffer, the curves and the step counter) every
--save-every decisions into results/highway_dqn/v{N}_s{seed}.state/, so that a run
stopped by --minutes, a kill or a crash carries on with `--resume v{N}_s{seed}`: the
saved settings are used, with this command's --timesteps and --minutes. Each segment
writes the checkpoint.
"""
from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

from sncbf_mj.common.cli import parse_dataclass, run_command  # noqa: E402
from sncbf_mj.common.paths import CHECKPOINTS, RESULTS_DIR  # noqa: E402
from sncbf_mj.common.validation import check_int  # noqa: E402
from sncbf_mj.training.highway_dqn import DQNTrainingConfig, save_dqn, train_dqn  # noqa: E402
from sncbf_mj.training.resumable import RunState, refuse_changes, resume_flag, saved_config  # noqa: E402

RESUMABLE = ("timesteps", "minutes")
"""The settings a resumed run takes from its command line; the rest are the run's own."""


def dqn_path(vehicles: int):
    return CHECKPOINTS / f"dqn_highway_v{vehicles}.zip"


@dataclass(frozen=True)
class Args:
    config: DQNTrainingConfig = field(default_factory=DQNTrainingConfig)
    out: str = ""
    """Checkpoint path; default checkpoints/dqn_highway_v{N}.zip."""
    resume: str = ""
    """A run to carry on: its name under results/highway_dqn (e.g. v6_s0) or its state
    folder; its saved settings are used, with --timesteps and --minutes from here."""
    save_every: int = 5_000
    """Decisions between saves of the run's state."""
    run_root: str = ""
    """Folder for a new run's state, <run_root>/v{N}_s{seed}.state; default
    results/highway_dqn. A run that must outlive this machine (a fresh checkout loses
    results/) goes in a tracked folder such as checkpoints/runs, committed as it goes."""
    progress: bool = True

    def __post_init__(self):
        check_int("--save-every", self.save_every, low=1)


def state_folder(name: str, root: str = "") -> Path:
    path = Path(name.removesuffix("/"))
    if not path.is_absolute() and len(path.parts) == 1:
        path = Path(root or RESULTS_DIR / "highway_dqn") / path
    return path if path.name.endswith(".state") else path.with_name(path.name + ".state")


def parse(argv) -> tuple[Args, RunState]:
    """The command's Args and its run's state; with --resume, the config is the run's
    saved one with this command's flags applied, and other changes are refused."""
    name = resume_flag(argv)
    if not name:
        args = parse_dataclass(Args, argv, __doc__)
        cfg = args.config
        state = RunState(state_folder(f"v{cfg.vehicles}_s{cfg.seed}", args.run_root))
        if state.exists:
            raise ValueError(f"{state.folder} holds a saved run of this name; carry it on with "
                             f"--resume {state.folder}, or remove that folder "
                             "to start afresh")
        return args, state
    state = RunState(state_folder(name))
    if not state.exists:
        raise ValueError(f"--resume {name}: no saved run at {state.folder}; start it without "
                         "--resume")
    saved = saved_config(state, DQNTrainingConfig())
    args = parse_dataclass(Args, argv, __doc__, base=Args(config=saved))
    refuse_changes(saved, args.config, RESUMABLE)
    return args, state


def main(argv=None) -> dict:
    args, state = parse(argv)
    cfg = args.config
    model, report = train_dqn(cfg, progress=args.progress, state=state,
                              save_every=args.save_every)
    out = save_dqn(args.out or dqn_path(cfg.vehicles), model, report)
    last = report["curve"][-50:]
    rate = sum(r["collision"] for r in last) / max(1, len(last))
    print(f"wrote {out}: {report['timesteps']} of {cfg.timesteps} decisions in "
          f"{report['seconds']:.0f} s over {report['segments']} segment(s); last {len(last)} "
          f"training episodes: collision {rate:.2f}")
    if report["evaluations"]:
        e = report["evaluations"][-1]
        print(f"greedy evaluation at {e['timesteps']}: collision {e['collision_rate']:.2f}, "
              f"return {e['mean_return']:.1f}")
    if not report["complete"]:
        print(f"carry on with `python -m experiments.train_highway_dqn --resume "
              f"{state.folder}`")
    return report


if __name__ == "__main__":
    run_command(main)
