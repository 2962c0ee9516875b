"""Fit the learned ego dynamics for one robot from MuJoCo rollouts.

    python -m experiments.fit_dynamics --robot car [--seed 0] [--episodes 120]

Collects rollouts (random, smooth random and goal-seeking controls, with and without
pedestrians), fits a DynamicsModel with a held-out split and early stopping, and writes
    checkpoints/dynamics_<robot>.pt          weights, config, norm stats, git hash
    results/dynamics/<robot>/rollouts.npz    the data, with rollouts.json provenance
    results/dynamics/<robot>/accuracy.csv    1- and 10-step open-loop errors (held out)
    results/dynamics/<robot>/accuracy.md     the same as a table
    results/dynamics/<robot>/rollouts.png    predicted vs true 10-step rollouts
    results/dynamics/<robot>/learning.csv    train/val loss per epoch
"""
from __future__ import annotations

import dataclasses
import io
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import sncbf_mj  # noqa: F401
from sncbf_mj.training.dynamics_accuracy import constant_velocity_position_error, open_loop_errors, summary
from sncbf_mj.models.dynamics_checkpoint import save_dynamics
from sncbf_mj.models.dynamics import DynamicsConfig
from sncbf_mj.training.rollouts import RolloutConfig, collect
from sncbf_mj.training.dynamics_fit import FitConfig, fit
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.robots import NAVIGATION_ROBOTS

CHECKPOINT_DIR = REPO_DIR / "checkpoints"


@dataclass(frozen=True)
class Args:
    robot: str = "car"
    """One of sncbf_mj.robots.ROBOTS."""
    seed: int = 0
    episodes: int = 120
    """Rollout episodes (100 control steps each, fewer if the robot leaves the arena)."""
    control_dt: float = 0.1
    """[s] control period the model predicts ahead (CrowdNav's holonomic robot: 0.25)."""
    epochs: int = 300
    hidden: int = 128
    layers: int = 3
    out: str = ""
    """Checkpoint path; default checkpoints/dynamics_<robot>.pt."""
    results: str = ""
    """Report folder; default results/dynamics/<robot>."""
    progress: bool = True

    def __post_init__(self):
        if self.robot not in NAVIGATION_ROBOTS:
            raise ValueError(f"--robot {self.robot!r} is not a robot; choose one of {sorted(NAVIGATION_ROBOTS)}")
        check_int("--seed", self.seed, low=0)
        check_real("--control-dt", self.control_dt, low=0.0, low_open=True)
        for name in ("episodes", "epochs", "hidden", "layers"):
            check_int(f"--{name}", getattr(self, name), low=1)


def plot_rollouts(path: Path, errors: dict, robot: str, n: int = 12) -> None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    pred, truth, start = errors["pred"], errors["truth"], errors["start"]
    pick = np.linspace(0, len(pred) - 1, n).astype(int)
    fig, axes = plt.subplots(3, 4, figsize=(12, 9))
    for ax, i in zip(axes.ravel(), pick):
        t = np.vstack([start[i, :2], truth[i, :, :2]])
        p = np.vstack([start[i, :2], pred[i, :, :2]])
        ax.plot(t[:, 0], t[:, 1], "k.-", label="MuJoCo")
        ax.plot(p[:, 0], p[:, 1], "r.--", label="learned")
        ax.set_aspect("equal", "datalim")
        ax.set_title(f"end error {errors['position_m'][i] * 100:.1f} cm", fontsize=9)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{robot}: 10-step (1 s) open-loop rollouts on held-out data")
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=80)
    plt.close(fig)
    write_atomic(path, buf.getvalue())


def main(args: Args) -> dict:
    results = Path(args.results) if args.results else RESULTS_DIR / "dynamics" / args.robot
    ckpt = Path(args.out) if args.out else CHECKPOINT_DIR / f"dynamics_{args.robot}.pt"
    with StagedRun(results, "--results", {ckpt: "--out"}) as stage:  # all files, or none
        report = fit_and_report(args, stage.dir, stage.path_for(ckpt))
    print(f"wrote {ckpt} and {results}/")
    return report


def fit_and_report(args: Args, results: Path, ckpt: Path) -> dict:
    """Collect rollouts, fit, and write the checkpoint and the report folder."""
    rcfg = RolloutConfig(robot=args.robot, episodes=args.episodes, seed=args.seed,
                         control_dt=args.control_dt)
    data = collect(rcfg, args.progress)
    data.save(results / "rollouts.npz", rcfg)
    fcfg = FitConfig(epochs=args.epochs, seed=args.seed,
                     model=DynamicsConfig(hidden=args.hidden, layers=args.layers))
    model, history, train, held = fit(data, fcfg, args.progress)
    rows = summary(model, held)
    cv = float(np.median(constant_velocity_position_error(held, 10, args.control_dt)))
    report = {"robot": args.robot, "transitions": len(data), "train": len(train),
              "held_out": len(held), "epochs_run": len(history),
              "best_val_mse": min(h["val_mse"] for h in history), "accuracy": rows,
              "constant_velocity_10step_position_median_m": cv,
              "args": dataclasses.asdict(args), "git": git_hash()}
    save_dynamics(ckpt, model, args.robot, extra={"fit": dataclasses.asdict(fcfg),
                                                  "rollouts": dataclasses.asdict(rcfg),
                                                  "accuracy": rows})
    write_csv_atomic(results / "learning.csv", history)
    write_csv_atomic(results / "accuracy.csv", rows)
    md = ["| horizon | position median [m] | p90 | heading median [rad] | p90 | speed median [m/s] | p90 |",
          "|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['horizon_steps']} | {r['position_m_median']:.4f} | {r['position_m_p90']:.4f} | "
                  f"{r['heading_rad_median']:.4f} | {r['heading_rad_p90']:.4f} | "
                  f"{r['speed_mps_median']:.4f} | {r['speed_mps_p90']:.4f} |")
    write_atomic(results / "accuracy.md", ("\n".join(md) + "\n").encode())
    write_json_atomic(results / "report.json", report)
    plot_rollouts(results / "rollouts.png", open_loop_errors(model, held, 10), args.robot)
    print("\n".join(md))
    print(f"constant-velocity baseline, 10-step position median: {cv:.4f} m")
    return report


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())