"""Train PPO (stable-baselines3) among pedestrians, the paper's end-to-end RL baseline.

    python -m experiments.train_ppo --robot car [--timesteps 5000000] [--minutes 55] [--seed 0]
    python -m experiments.train_ppo --resume car_crossing_p6_s0 [--minutes 55] [--timesteps N]

Trains in the density study's "crossing" arena among 6 pedestrians (by default) with
SubprocVecEnv workers, then evaluates the deterministic policy on the same episodes the
density study uses at the training density (evaluation seeds 0-4, 10 episodes each).
Writes, together:
    checkpoints/ppo_<robot>_<arena>_p<N>.zip      SB3's zip + sncbf_mj.json (robot,
                                                  observation, provenance, evaluation)
    results/ppo/<robot>_<arena>_p<N>_s<seed>/     monitor_*.monitor.csv (every training
                                                  episode), learning.png, report.json
Seed 0 keeps the plain checkpoint name; other seeds add _s<seed>.

Runs are resumable. Training saves its state (SB3's model with its optimiser, the
VecNormalize statistics, the step counter and the Monitor CSVs) every --save-every steps
into results/ppo/<run>.state/, so a run stopped by --minutes, a kill or a crash carries
on with `--resume <run>`: the saved settings are used, with this command's --timesteps
(the target) and --minutes (this segment's budget). Every segment writes the checkpoint
and the run folder above, so the latest policy is always usable; report.json says
whether the target was reached.

With --bc-episodes N (and --warmup-timesteps 0) the policy first clones the density
study's SN-CBF row (its barrier and learned dynamics for the robot, STUDY_RULE) over N
episodes of the training scene (reset seeds 9,000,000 + 10,000 x seed + i, disjoint from
every evaluation seed), then PPO fine-tunes it (optionally after
--critic-warmup-timesteps with the actor frozen).
"""
from __future__ import annotations

import shutil
import tempfile
from dataclasses import dataclass, field, replace
from multiprocessing import get_context
from pathlib import Path

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.common.settings import non_default
from sncbf_mj.common.validation import check_int
from sncbf_mj.evaluation.demonstrations import collect_demonstrations, merge_demonstrations
from sncbf_mj.evaluation.runner import evaluate, summarise_rows
from sncbf_mj.evaluation.specs import ControllerSpec, EvalProtocol, ScenarioSpec
from sncbf_mj.render.plots import plot_rl_learning
from sncbf_mj.training.ppo import PRESETS, PPOTrainingConfig, read_monitor, save_ppo, train_ppo
from sncbf_mj.training.resumable import RunState, refuse_changes, resume_flag, saved_config


DEMONSTRATION_SEED_START = 9_000_000
"""Teacher episodes use reset seeds from here (evaluation seeds s give 100000 s + e)."""


def demonstration_seeds(cfg: PPOTrainingConfig) -> list[int]:
    start = DEMONSTRATION_SEED_START + 10_000 * cfg.seed
    return list(range(start, start + cfg.bc_episodes))


def _collect(job):
    return collect_demonstrations(*job)


def teacher_demonstrations(cfg: PPOTrainingConfig, workers: int = 2) -> dict:
    """The density study's SN-CBF row driving cfg.bc_episodes training-scene episodes."""
    from experiments.density_study import ARENA, controller_spec
    if cfg.arena != ARENA:
        raise ValueError(f"--bc-episodes clones the density study's SN-CBF, trained in the "
                         f"{ARENA!r} arena; use --arena {ARENA}")
    teacher = controller_spec("sncbf", cfg.robot)
    scenario = ScenarioSpec(cfg.robot, cfg.pedestrians, cfg.arena)
    interface = {"nearest": cfg.nearest, "history": cfg.history,
                 "sensing_radius": cfg.sensing_radius, "approach_features": cfg.approach_features}
    seeds = demonstration_seeds(cfg)
    chunks = [seeds[i::workers] for i in range(workers) if seeds[i::workers]]
    with get_context("spawn").Pool(len(chunks)) as pool:
        parts = pool.map(_collect, [(scenario, teacher, c, interface) for c in chunks])
    return merge_demonstrations(parts)


def default_checkpoint(cfg: PPOTrainingConfig) -> Path:
    tail = "" if cfg.seed == 0 else f"_s{cfg.seed}"
    return REPO_DIR / "checkpoints" / f"ppo_{cfg.robot}_{cfg.arena}_p{cfg.pedestrians}{tail}.zip"


@dataclass(frozen=True)
class Args:
    config: PPOTrainingConfig = field(default_factory=PPOTrainingConfig)
    eval_seeds: int = 5
    """Evaluation seeds 0..n-1 for the report (choices are made on seeds 0-9)."""
    eval_episodes: int = 10
    """Episodes per evaluation seed."""
    out: str = ""
    """Checkpoint path; default checkpoints/ppo_<robot>_<arena>_p<N>.zip."""
    run_dir: str = ""
    """Run folder; default results/ppo/<robot>_<arena>_p<N>_s<seed>."""
    progress: bool = True
    resume: str = ""
    """A run to carry on: its name under results/ppo (e.g. car_crossing_p6_s0) or its
    folder; its saved settings are used, with --timesteps and --minutes from here."""
    save_every: int = 100_000
    """Environment steps between saves of the run's state."""
    preset: str = ""
    """Settings of a reference PPO: crowdnav_dsrnn (training.ppo.CROWDNAV_PPO: envs,
    hyperparameters, discomfort). The flags it sets cannot be given as well."""

    def __post_init__(self):
        check_int("--eval-seeds", self.eval_seeds, low=0)
        check_int("--eval-episodes", self.eval_episodes, low=1)
        check_int("--save-every", self.save_every, low=1)
        if self.preset and self.preset not in PRESETS:
            raise ValueError(f"--preset {self.preset!r}: choose one of {sorted(PRESETS)}")


def with_preset(cfg: PPOTrainingConfig, name: str) -> PPOTrainingConfig:
    """cfg with the preset's settings; a flag the preset also sets is an error."""
    preset = PRESETS[name]
    given = non_default(cfg)
    clash = sorted(k for k in preset if k in given and k != "hyper") + \
        sorted(given.get("hyper", {}))
    if clash:
        raise ValueError(f"--preset {name} sets {clash}; drop those flags or the preset")
    return replace(cfg, **preset)


RESUMABLE = ("timesteps", "minutes")
"""The settings a resumed run takes from its command line; the rest are the run's own."""


def state_folder(run_dir: Path) -> Path:
    return run_dir.with_name(run_dir.name + ".state")


def resumed_args(argv) -> tuple[Args, Path] | None:
    """With --resume RUN in argv: (Args whose config is the run's saved one with this
    command's flags applied, the run folder); None without --resume. A flag that changes
    a setting other than RESUMABLE is an error."""
    name = resume_flag(argv)
    if not name:
        return None
    run_dir = Path(name.removesuffix("/").removesuffix(".state"))
    if not run_dir.is_absolute() and len(run_dir.parts) == 1:
        run_dir = RESULTS_DIR / "ppo" / run_dir
    state = RunState(state_folder(run_dir))
    if not state.exists:
        raise ValueError(f"--resume {name}: no saved run at {state.folder}; start it "
                         "without --resume")
    saved = saved_config(state, PPOTrainingConfig())
    args = parse_dataclass(Args, argv, __doc__, base=Args(config=saved))
    refuse_changes(saved, args.config, RESUMABLE)
    if args.preset:
        raise ValueError("--resume uses the run's saved settings; drop --preset")
    return args, run_dir


def resume_reference(run_dir: Path) -> str:
    """What --resume takes for `run_dir`: its name under results/ppo, else its state folder."""
    if run_dir.parent == RESULTS_DIR / "ppo":
        return run_dir.name
    folder = state_folder(run_dir)
    try:
        return str(folder.resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(folder)


def main(argv=None) -> dict:
    resumed = resumed_args(argv)
    if resumed is not None:
        args, run_dir = resumed
        cfg = args.config
    else:
        args = parse_dataclass(Args, argv, __doc__)
        cfg = with_preset(args.config, args.preset) if args.preset else args.config
        name = f"{cfg.robot}_{cfg.arena}_p{cfg.pedestrians}_s{cfg.seed}"
        run_dir = Path(args.run_dir) if args.run_dir else RESULTS_DIR / "ppo" / name
    out = Path(args.out) if args.out else default_checkpoint(cfg)
    state = RunState(state_folder(run_dir))
    if state.exists and not args.resume:
        raise ValueError(f"{state.folder} holds a saved run of this name; carry it on with "
                         f"--resume {resume_reference(run_dir)}, or remove that folder to start afresh")
    demos = teacher_demonstrations(cfg) if cfg.bc_episodes and not state.exists else None
    model, report = train_ppo(cfg, progress=args.progress, demonstrations=demos, state=state,
                              save_every=args.save_every)
    with StagedRun(run_dir, "--run-dir", extra={out: "--out"}) as stage:
        for f in state.folder.glob("monitor_*.monitor.csv"):
            shutil.copyfile(f, stage.dir / f.name)
        rows = read_monitor(stage.dir)
        report["training_episodes"] = len(rows)
        if args.eval_seeds:
            with tempfile.TemporaryDirectory() as tmp:
                probe = save_ppo(Path(tmp) / "policy.zip", model, cfg, report)
                ev = evaluate(ScenarioSpec(cfg.robot, cfg.pedestrians, cfg.arena),
                              [ControllerSpec("ppo", {"policy": str(probe)})],
                              EvalProtocol(tuple(range(args.eval_seeds)), args.eval_episodes,
                                           workers=2), progress=args.progress)
            s = summarise_rows(ev)["ppo"]
            report["evaluation"] = {"seeds": list(range(args.eval_seeds)),
                                    "episodes_per_seed": args.eval_episodes, **s}
        save_ppo(stage.path_for(out), model, cfg, report)
        write_json_atomic(stage.dir / "report.json", report)
        plot_rl_learning(stage.dir / "learning.png", rows,
                         f"PPO, {cfg.robot}, {cfg.pedestrians} pedestrians ({cfg.arena})")
    print({k: report[k] for k in ("timesteps", "wall_s", "training_episodes", "complete")},
          report.get("evaluation"))
    print(f"wrote {out} and {run_dir}/")
    if not report["complete"]:
        print(f"{report['timesteps']} of {cfg.timesteps} steps; carry on with "
              f"`python -m experiments.train_ppo --resume {resume_reference(run_dir)}`")
    return report


if __name__ == "__main__":
    run_command(main)