"""Train an SN-CBF in two phases: initial training, then boundary refinement.

    python -m experiments.train_sncbf --robot car --pedestrians 6 --seed 0 [--resume]

Needs the robot's learned dynamics (checkpoints/dynamics_<robot>.pt, from
`python -m experiments.fit_dynamics`). Writes to results/sncbf/<robot>_p<N>_s<seed>/:
learning.csv/.png (paper Fig. 4), landscape.png (Fig. 2c) and report.json
(see sncbf_mj/training/pipeline.py), and the final checkpoint to
checkpoints/sncbf_<robot>_p<N>.pt for seed 0, ..._s<seed>.pt otherwise (or --out);
outside the twin's room (--arena crossing, the density study's) the names carry the
arena: sncbf_<robot>_crossing_p<N>.pt.
The run folder and checkpoint appear together when the run succeeds; the resume file
<run-dir>.resume.pt beside the folder survives a failed run, for --resume.

Every setting of the run (data, training, loss, model) is a flag with its default;
the defaults extend the paper's procedure in five ways (a 5-period MuJoCo check, escape
transitions for the CBF term, pre-contact candidates, the sampling goal-seeker among
the data policies, pairs whose ego state leads the history by one period); --paper
runs the paper's procedure exactly. docs/world.md records what each changed.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.render.plots import plot_landscape, plot_learning
from sncbf_mj.training.pipeline import BarrierTrainingConfig, paper_procedure, train_barrier


@dataclass(frozen=True)
class Args:
    config: BarrierTrainingConfig = field(default_factory=BarrierTrainingConfig)
    paper: bool = False
    """The paper's procedure exactly: replaces the five extended settings with the
    paper's (training.pipeline.paper_procedure)."""
    resume: bool = False
    """Continue from <run-dir>.resume.pt, which every run keeps beside its run folder
    (after phase 1 and after each refinement round)."""
    out: str = ""
    """Final checkpoint path; default checkpoints/sncbf_<robot>_p<N>.pt for seed 0,
    checkpoints/sncbf_<robot>_p<N>_s<seed>.pt for other seeds."""
    run_dir: str = ""
    """Run folder; default results/sncbf/<robot>_p<N>_s<seed>."""
    dynamics: str = ""
    """Dynamics checkpoint; default checkpoints/dynamics_<robot>.pt."""
    progress: bool = True


def run_name(robot: str, pedestrians: int, arena: str = "room") -> str:
    """sncbf_<robot>_p<N> in the twin's room, sncbf_<robot>_<arena>_p<N> elsewhere."""
    return f"{robot}_p{pedestrians}" if arena == "room" else f"{robot}_{arena}_p{pedestrians}"


def default_checkpoint(robot: str, pedestrians: int, seed: int, arena: str = "room",
                       model: str = "sncbf") -> Path:
    """Where a training run writes by default: seed 0 keeps the plain name; a B-MA-CBF
    (--model bmacbf) is bmacbf_<...>.pt."""
    suffix = "" if seed == 0 else f"_s{seed}"
    return REPO_DIR / "checkpoints" / f"{model}_{run_name(robot, pedestrians, arena)}{suffix}.pt"


def draw_figures(run: Path, trainer, held, worlds, env, test_curve=()) -> None:
    plot_learning(run / "learning.png", trainer.history, test_curve)
    if not getattr(trainer.model, "pooled", False):  # the landscape is per pedestrian
        plot_landscape(run / "landscape.png", trainer.model, held, worlds, env)


def main(a: Args) -> dict:
    cfg = paper_procedure(a.config) if a.paper else a.config
    d = cfg.data
    run = Path(a.run_dir) if a.run_dir else (
        RESULTS_DIR / cfg.model / f"{run_name(d.robot, d.pedestrians, d.arena)}_s{cfg.seed}")
    out = Path(a.out) if a.out else default_checkpoint(d.robot, d.pedestrians, cfg.seed, d.arena,
                                                       cfg.model)
    dyn = Path(a.dynamics) if a.dynamics else REPO_DIR / "checkpoints" / f"dynamics_{d.robot}.pt"
    if not dyn.is_file():
        raise ValueError(f"--dynamics: no learned dynamics at {dyn}; fit them first with "
                         f"`python -m experiments.fit_dynamics --robot {d.robot}`")
    resume_path = run.with_name(run.name + ".resume.pt")
    with StagedRun(run, "--run-dir", {out: "--out"}) as stage:  # all files, or none
        report = train_barrier(cfg, dyn, stage.dir, stage.path_for(out), resume_path,
                               resume=a.resume, progress=a.progress, figures=draw_figures)
    print(f"wrote {out} and {run}/ in {report['wall_s']:.0f} s")
    return report


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())