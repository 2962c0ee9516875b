"""The whole SN-CBF training run as named steps: data, split, phase 1, refinement, outputs.

    cfg = BarrierTrainingConfig(data=DataConfig(robot="car", pedestrians=2))
    report = train_barrier(cfg, dynamics_path, run_dir, out)

`BarrierTrainingConfig`'s defaults are the project's procedure; `paper_procedure(cfg)`
gives the paper's (one-period refinement check, nominal data policies, synchronous
pairs). The resume file (after phase 1 and every refinement round) sits where the caller
says; the run folder holds learning.csv/.png (the loss terms per epoch, paper Fig. 4), landscape.png (Fig. 2c) and
report.json (class balance, refinement log, held-out quality before and after, timing).
"""
from __future__ import annotations

import dataclasses
import io
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.common.io import git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.controllers.sncbf import SNCBFController
from sncbf_mj.models.barrier import SNCBF, BarrierTraining, SNCBFConfig
from sncbf_mj.models.barrier_checkpoint import ARCHITECTURES, save_sncbf
from sncbf_mj.models.bmacbf import BMACBF, BMACBFConfig
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.scenarios.arenas import get_arena
from sncbf_mj.training.barrier_data import (PAPER_DATA, DataConfig, PairData, collect_pairs,
                                            make_env, to_neighbour_sets)
from sncbf_mj.training.losses import LossConfig
from sncbf_mj.training.progress_evaluation import deployed_test, epochs_to_test
from sncbf_mj.training.refinement import refine_round, stop_refining
from sncbf_mj.training.viability import (apply_labels, escape_fractions, margin_grades,
                                        viability_labels)
from sncbf_mj.training.trainer import (ONPOLICY_RULES, PAPER_TRAINING, PairTensors, TrainConfig,
                                      Trainer, quality)


@dataclass(frozen=True)
class BarrierTrainingConfig:
    """Everything a training run depends on, each setting defined once."""

    data: DataConfig = field(default_factory=DataConfig)
    train: TrainConfig = field(default_factory=TrainConfig)
    loss: LossConfig = field(default_factory=LossConfig)
    model: str = "sncbf"
    """The barrier network: "sncbf" (MLP + LSTM per pedestrian history) or "bmacbf"
    (B-MA-CBF: max-pooled current states of the nearest neighbours); the same data,
    losses, refinement and budget."""
    sncbf: SNCBFConfig = field(default_factory=SNCBFConfig)
    bmacbf: BMACBFConfig = field(default_factory=BMACBFConfig)
    seed: int = 0
    """Seeds the data, the held-out split, the trainer and on-policy rounds."""
    held_out_fraction: float = 0.2
    """Fraction of data episodes kept out of training, for the quality figures."""
    test_every: int = 0
    """Test the deployed controller every this many phase-1 epochs and after every
    refinement round (paper Fig. 4, plot 1; 0: only once, after training: the report's
    deployed_test, with the learned set's measured invariance).
    training.progress_evaluation."""
    test_episodes: int = 20
    """Fixed episodes per test (reset seeds 0 .. test_episodes - 1)."""
    test_pedestrians: int = 0
    """Pedestrians in the test episodes, in the training arena (0: the arena's
    `test_pedestrians`, 60 in the room and the crossing, 20 in CrowdNav's scene)."""

    def __post_init__(self):
        check_int("BarrierTrainingConfig.seed", self.seed, low=0)
        check_int("BarrierTrainingConfig.test_pedestrians", self.test_pedestrians, low=0)
        if bool(self.train.grade_viability_horizon) != bool(self.loss.grade_weight):
            raise ValueError("graded margins need both TrainConfig.grade_viability_horizon > 0 "
                             "and LossConfig.grade_weight > 0 (--grade-viability-horizon H "
                             "--grade-weight W), or neither")
        if self.model not in ARCHITECTURES:
            raise ValueError(f"BarrierTrainingConfig.model={self.model!r}; choose one of "
                             f"{ARCHITECTURES}")
        check_real("BarrierTrainingConfig.held_out_fraction", self.held_out_fraction, low=0.0,
                   high=1.0, low_open=True, high_open=True)

def paper_procedure(cfg: BarrierTrainingConfig) -> BarrierTrainingConfig:
    """The same run with the paper's procedure (PAPER_DATA and PAPER_TRAINING)."""
    return dataclasses.replace(cfg, data=dataclasses.replace(cfg.data, **PAPER_DATA),
                               train=dataclasses.replace(cfg.train, **PAPER_TRAINING))


# -- the steps -----------------------------------------------------------------------
def split_held_out(pairs: PairData, episodes: int, fraction: float, seed: int):
    """(held-out pairs, training pairs): whole episodes on each side."""
    rng = np.random.default_rng(seed)
    held_eps = rng.choice(episodes, max(1, int(episodes * fraction)), replace=False)
    mask = np.isin(pairs.episode, held_eps)
    return pairs.subset(mask), pairs.subset(~mask)


def build_trainer(cfg: BarrierTrainingConfig, env, train_pairs: PairData, dynamics=None) -> Trainer:
    """dynamics: the learned dynamics (the decrease term's; needed when it is on)."""
    data = PairTensors(train_pairs)  # held-out episodes never reach training
    training = BarrierTraining(gamma=cfg.loss.gamma, sensing_radius=cfg.data.radius())
    if cfg.model == "bmacbf":
        model = BMACBF(env.robot.state_dim, training, cfg.bmacbf)
    else:
        model = SNCBF(env.robot.state_dim, cfg.data.history_len, training, cfg.sncbf)
    model.set_ego_normalisation(data.x)
    return Trainer(model, data, cfg.train, dt=env.config.control_dt, loss=cfg.loss,
                   ego_lead=cfg.data.ego_lead, seed=cfg.seed, dynamics=dynamics, robot=env.robot)


def set_margin_grades(tc: TrainConfig, trainer: Trainer, train_pairs: PairData, worlds: list,
                      env) -> dict:
    """Grade the trainer's collected safe pairs by their escape fractions
    (TrainConfig.grade_viability_horizon); returns a summary for the report."""
    reach = env.physics.robot_reach + env.obstacle_radius()
    fractions = escape_fractions(train_pairs, worlds, env.robot, trainer.dynamics, reach,
                                 tc.grade_viability_horizon, tc.refine_viability_grid,
                                 tc.grade_near)
    grades = margin_grades(np.where(train_pairs.unsafe, 1.0, fractions), tc.grade_full_fraction)
    trainer.data.grade[trainer.pair_rows[:len(train_pairs)]] = torch.as_tensor(grades, dtype=torch.float32)
    safe = grades[~train_pairs.unsafe]
    return {"graded_safe_pairs": int((safe < 1).sum()), "safe_pairs": int(len(safe)),
            "no_escape_left": int((fractions[~train_pairs.unsafe] == 0).sum()),
            "grade_quantiles_1_5_25": np.quantile(safe, [0.01, 0.05, 0.25]).tolist()}


class Resume:
    """resume.pt in the run folder: the trainer, its tensors and how far the run got."""

    def __init__(self, path: Path, trainer: Trainer):
        self.path, self.trainer = path, trainer
        self.stage = {"phase1": False, "rounds": 0, "stopped": False}

    def load(self, n_train_pairs: int) -> None:
        saved = torch.load(self.path, map_location="cpu", weights_only=False)
        self.trainer.restore(saved["trainer"])
        # on-policy pairs of earlier rounds stay in the tensors as training data, but
        # their world states are gone, so only the nominal pairs remain candidates
        self.trainer.pair_rows = self.trainer.pair_rows[:n_train_pairs]
        self.trainer.data.__dict__.update(saved["tensors"])
        if "grade" not in saved["tensors"]:  # a resume file that holds no grades: ungraded
            self.trainer.data.grade = torch.ones(len(self.trainer.data))
        self.stage = saved["stage"]

    def save(self) -> None:
        buf = io.BytesIO()
        torch.save({"trainer": self.trainer.snapshot(), "tensors": dict(self.trainer.data.__dict__),
                    "stage": dict(self.stage)}, buf)
        write_atomic(self.path, buf.getvalue())


def refinement_phase(cfg: BarrierTrainingConfig, trainer: Trainer, env, dynamics,
                     train_pairs: PairData, worlds: list, resume: Resume, progress: bool,
                     tester=None) -> None:
    """Rounds of (optional on-policy data,) refinement check and retraining until
    `stop_refining` or TrainConfig.refine_rounds."""
    tc, stage = cfg.train, resume.stage
    onpolicy_rng = np.random.default_rng([cfg.seed, 1])
    while not stage["stopped"] and stage["rounds"] < tc.refine_rounds:
        if tc.onpolicy_episodes:
            ctrl = SNCBFController(env.robot, dynamics, trainer.model,
                                   ONPOLICY_RULES[tc.onpolicy_rule],
                                   generator=torch.Generator().manual_seed(cfg.seed + stage["rounds"]),
                                   control_dt=env.config.control_dt,
                                   obstacle_radius=env.obstacle_radius())
            new, new_worlds = collect_pairs(
                cfg.data, env, progress, policy=lambda ep, r: (lambda obs: ctrl.decide(obs).action),
                episodes=tc.onpolicy_episodes, rng=onpolicy_rng,
                episode_offset=cfg.data.episodes + stage["rounds"] * tc.onpolicy_episodes,
                desc="on-policy data")
            if tc.label_viability_horizon:  # mining: the controller's own dead ends
                doomed = viability_labels(new, new_worlds, env, tc.label_viability_horizon,
                                          tc.refine_viability_grid, progress)
                print(f"on-policy viability labels: {int(doomed.sum())} of "
                      f"{int((~new.unsafe).sum())} safe pairs have no escape plan")
                new = apply_labels(new, doomed)
            if cfg.model == "bmacbf":
                new = to_neighbour_sets(new, cfg.bmacbf.neighbours)
            train_pairs = train_pairs.concat(new, len(worlds))
            worlds = worlds + new_worlds
            trainer.add_pairs(new)
            print(f"on-policy round {stage['rounds'] + 1}: {new.class_balance()}")
        entry = refine_round(trainer, env, dynamics, train_pairs, worlds, progress)
        print(f"refinement round {entry['round']}: {entry}")
        trainer.train_epochs(tc.refine_epochs, f"refine{entry['round']}", progress)
        if tester is not None:
            tester(f"refine{entry['round']}")
        stage["rounds"] += 1
        stage["stopped"] = stop_refining(trainer.refine_log, tc.refine_patience)
        resume.save()


def write_learning_curves(run: Path, history: list[dict]) -> None:
    """learning.csv: the loss terms per epoch, both phases."""
    write_csv_atomic(run / "learning.csv", history)


# -- the run -------------------------------------------------------------------------
def train_barrier(cfg: BarrierTrainingConfig, dynamics_path: str | Path, run: str | Path,
                  out: str | Path, resume_path: str | Path, resume: bool = False,
                  progress: bool = True, figures=None) -> dict:
    """Train, write the checkpoint to `out` and the run folder `run`; returns the report.

    resume_path: the resume file, written after phase 1 and every refinement round and
    read first when `resume` is set.
    figures: optional callable(run, trainer, held_pairs, worlds, env) that draws the
    run's figures (experiments.train_sncbf passes one from sncbf_mj.render.plots)."""
    t0 = time.perf_counter()
    run, out = Path(run), Path(out)
    torch.manual_seed(cfg.seed)
    robot = cfg.data.robot
    dynamics, dyn_meta = load_dynamics(dynamics_path, robot=robot)
    env = make_env(cfg.data)
    pairs, worlds = collect_pairs(cfg.data, env, progress=progress, dynamics=dynamics, seed=cfg.seed)
    contact_balance = pairs.class_balance()
    if cfg.train.label_viability_horizon:
        doomed = viability_labels(pairs, worlds, env, cfg.train.label_viability_horizon,
                                  cfg.train.refine_viability_grid, progress)
        pairs = apply_labels(pairs, doomed)
        print(f"viability labels: {int(doomed.sum())} of {contact_balance['safe']} safe pairs "
              f"have no escape plan; unsafe {contact_balance['unsafe']} -> {int(pairs.unsafe.sum())}")
    if cfg.model == "bmacbf":  # one sample per step: the sensed set
        pairs = to_neighbour_sets(pairs, cfg.bmacbf.neighbours)
    timing = {"data_s": time.perf_counter() - t0}
    held, train_pairs = split_held_out(pairs, cfg.data.episodes, cfg.held_out_fraction, cfg.seed)
    balance = {"all": pairs.class_balance(), "held_out": held.class_balance(),
               "contact_labels": contact_balance}
    print(f"class balance: {balance['all']}")

    trainer = build_trainer(cfg, env, train_pairs, dynamics)
    state = Resume(Path(resume_path), trainer)
    if resume and state.path.is_file():
        state.load(len(train_pairs))
        print(f"resumed from {state.path}: {state.stage}")
    elif cfg.train.grade_viability_horizon:
        balance["graded"] = set_margin_grades(cfg.train, trainer, train_pairs, worlds, env)
        print(f"graded margins: {balance['graded']}")
    dt = env.config.control_dt
    test_curve: list[dict] = []

    def test() -> dict:
        n = cfg.test_pedestrians or get_arena(cfg.data.arena).test_pedestrians
        return deployed_test(trainer.model, dynamics, robot, cfg.data.arena, n,
                             cfg.test_episodes, cfg.data.history_len)

    def tester(phase: str) -> None:
        t = test()
        test_curve.append({"epoch": len(trainer.history) - 1, "phase": phase, **t})
        print(f"test after epoch {len(trainer.history) - 1} ({phase}): failure rate "
              f"{t['failure_rate']:.2f}, forward invariance {t['forward_invariance']:.3f}")

    points = epochs_to_test(cfg.train.epochs, cfg.test_every)
    after_epoch = (lambda i: tester("initial") if i in points else None) if points else None
    if not state.stage["phase1"]:
        t1 = time.perf_counter()
        trainer.train_epochs(cfg.train.epochs, "initial", progress, after_epoch)
        timing["phase1_s"] = time.perf_counter() - t1
        state.stage["phase1"] = True
        state.save()
    before = quality(trainer.model, held, cfg.loss, dt)
    if state.stage["rounds"] == 0:
        state.stage["quality_before"] = before
    print(f"held-out quality after phase 1: {state.stage.get('quality_before', before)}")
    t2 = time.perf_counter()
    refinement_phase(cfg, trainer, env, dynamics, train_pairs, worlds, state, progress,
                     tester if cfg.test_every else None)
    timing["phase2_s"] = time.perf_counter() - t2
    after = quality(trainer.model, held, cfg.loss, dt)
    print(f"held-out quality after refinement: {after}")
    final_test = test_curve[-1] if test_curve else {"phase": "final", **test()}
    print(f"the trained barrier, deployed on the test episodes: {final_test}")

    write_learning_curves(run, trainer.history)
    if test_curve:
        write_csv_atomic(run / "test_curve.csv", test_curve)
    if figures is not None:
        figures(run, trainer, held, worlds, env, test_curve)
    report = {"robot": robot, "model": cfg.model, "pedestrians": cfg.data.pedestrians, "seed": cfg.seed,
              "parameters": trainer.model.n_parameters(), "class_balance": balance,
              "refinement": trainer.refine_log,
              "quality_before_refinement": state.stage.get("quality_before", before),
              "quality_after_refinement": after, "test_curve": test_curve,
              "deployed_test": final_test,
              "wall_s": time.perf_counter() - t0,
              "timing_s": timing, "dynamics_checkpoint": str(dynamics_path),
              "dynamics_git": dyn_meta.get("git"), "config": dataclasses.asdict(cfg),
              "git": git_hash()}
    save_sncbf(out, trainer.model, robot, extra=report)
    write_json_atomic(run / "report.json", report)
    return report
