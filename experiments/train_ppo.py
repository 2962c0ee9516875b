"""Train PPO (stable-baselines3) among pedestrians, the paper's end-to-end RL baseline.

    python -m experiments.train_ppo --robot car [--timesteps 2000000] [--minutes 55] [--seed 0]

Trains in the density study's "crossing" arena among 6 pedestrians (by default) with
SubprocVecEnv workers, then evaluates the deterministic policy on the same episodes the
density study uses at the training density (evaluation seeds 0-4, 10 episodes each).
Writes, together:
    checkpoints/ppo_<robot>_<arena>_p<N>.zip      SB3's zip + sncbf_mj.json (robot,
                                                  observation, provenance, evaluation)
    results/ppo/<robot>_<arena>_p<N>_s<seed>/     monitor_*.monitor.csv (every training
                                                  episode), learning.png, report.json
Seed 0 keeps the plain checkpoint name; other seeds add _s<seed>.

With --bc-episodes N (and --warmup-timesteps 0) the policy first clones the density
study's SN-CBF row (its barrier and learned dynamics for the robot, STUDY_RULE) over N
episodes of the training scene (reset seeds 9,000,000 + 10,000 x seed + i, disjoint from
every evaluation seed), then PPO fine-tunes it (optionally after
--critic-warmup-timesteps with the actor frozen).
"""
from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from multiprocessing import get_context
from pathlib import Path

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.common.validation import check_int
from sncbf_mj.evaluation.demonstrations import collect_demonstrations, merge_demonstrations
from sncbf_mj.evaluation.runner import evaluate, summarise_rows
from sncbf_mj.evaluation.specs import ControllerSpec, EvalProtocol, ScenarioSpec
from sncbf_mj.render.plots import plot_rl_learning
from sncbf_mj.training.ppo import PPOTrainingConfig, read_monitor, save_ppo, train_ppo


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

    def __post_init__(self):
        check_int("--eval-seeds", self.eval_seeds, low=0)
        check_int("--eval-episodes", self.eval_episodes, low=1)


def main(argv=None) -> dict:
    args = parse_dataclass(Args, argv, __doc__)
    cfg = args.config
    out = Path(args.out) if args.out else default_checkpoint(cfg)
    name = f"{cfg.robot}_{cfg.arena}_p{cfg.pedestrians}_s{cfg.seed}"
    run_dir = Path(args.run_dir) if args.run_dir else RESULTS_DIR / "ppo" / name
    with StagedRun(run_dir, "--run-dir", extra={out: "--out"}) as stage:
        demos = teacher_demonstrations(cfg) if cfg.bc_episodes else None
        model, report = train_ppo(cfg, stage.dir, progress=args.progress, demonstrations=demos)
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
    print({k: report[k] for k in ("timesteps", "wall_s", "training_episodes")},
          report.get("evaluation"))
    print(f"wrote {out} and {run_dir}/")
    return report


if __name__ == "__main__":
    run_command(main)