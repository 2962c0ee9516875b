"""Train an SN-CBF in two phases: initial training, then boundary refinement.

    python -m experiments.train_sncbf --robot car --pedestrians 6 --seed 0 [--resume]

Needs the robot's learned dynamics (checkpoints/dynamics_<robot>.pt, from
`python -m experiments.fit_dynamics`). Writes to results/sncbf/<robot>_p<N>_s<seed>/:
    resume.pt          checkpoint after phase 1 and after each refinement round
    learning.csv/.png  the three loss terms per epoch, both phases (paper Fig. 4)
    landscape.png      aggregated barrier around the robot for a sample crowd (Fig. 2c)
    report.json        class balance, new unsafe samples per round, quality before and
                       after refinement on held-out episodes, wall time
and the final checkpoint to checkpoints/sncbf_<robot>_p<N>.pt (or --out).

Defaults extend the paper's procedure in five ways, each its own flag (see
sncbf_mj/sncbf/train.py and data.py): a 5-period MuJoCo check (--refine-horizon), escape
transitions for the CBF term (--refine-transitions), the approach to every collected
contact as candidates (--refine-pre-contact), the barrier-free sampling goal-seeker
among the data policies (--data-policies), and pairs whose ego state leads the
pedestrian history by one period, the pair the online controller scores (--ego-lead 1).
--paper-refinement runs the paper's procedure exactly. On the hardware twin these took
SN-CBF's failure rate from 0.63 to 0.41-0.51 (six trainings; see README).
"""
from __future__ import annotations

import csv
import dataclasses
import io
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

import sncbf_mj  # noqa: F401
from sncbf_mj.cli import parse_dataclass
from sncbf_mj.controllers.sncbf_controller import SNCBFController, SNCBFControllerConfig
from sncbf_mj.dynamics.checkpoint import load_dynamics
from sncbf_mj.io import git_hash, write_atomic, write_json_atomic
from sncbf_mj.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.sncbf.checkpoint import save_sncbf
from sncbf_mj.sncbf.data import DataConfig, collect_pairs, make_env
from sncbf_mj.sncbf.losses import LossConfig
from sncbf_mj.sncbf.model import SNCBF, SNCBFConfig
from sncbf_mj.sncbf.plots import plot_landscape, plot_learning
from sncbf_mj.sncbf.train import PairTensors, TrainConfig, Trainer, quality


@dataclass(frozen=True)
class Args:
    robot: str = "car"
    pedestrians: int = 6
    """Pedestrians in the training scene (the hardware twin trains with 2)."""
    seed: int = 0
    episodes: int = 300
    """Data-collection episodes of 15 s."""
    epochs: int = 80
    """Phase 1 epochs (50 minibatch steps each)."""
    refine_rounds: int = 6
    refine_epochs: int = 12
    lr_final: float = 1.0
    """Cosine learning-rate decay within each phase down to this fraction (1: constant)."""
    refine_patience: int = 1
    """Stop refining after this many rounds without a new lowest count of new unsafe
    samples (1: stop as soon as the count stops falling)."""
    refine_candidates: int = 600
    """Boundary pairs checked per refinement round."""
    history_len: int = 8
    gamma: float = 0.1
    kappa: float = 1.0
    onpolicy_episodes: int = 0
    """Per refinement round, episodes of the current SN-CBF controller in the training
    scene whose pairs join the data and the refinement candidates (0: off, the paper's
    procedure, which refines around the nominal demonstrations only)."""
    refine_invariance: bool = False
    """Also treat states whose best action leaves the safe set as unsafe (an extension
    of the paper's collision check; see sncbf_mj/sncbf/train.py)."""
    refine_horizon: int = 5
    """Control periods simulated by each refinement check (1: the paper's check; see
    sncbf_mj/sncbf/train.py)."""
    data_policies: str = "goal_seeking,sampling_goal,potential_field,sampling_goal"
    """Comma-separated nominal controllers for the data, taken in turn by episode
    (goal_seeking, potential_field, sampling_goal; see sncbf_mj/sncbf/data.py)."""
    refine_pre_contact: int = 10
    """Also check the safe pairs of the last N control periods before each collected
    contact (0: off, the paper's boundary set only)."""
    refine_transitions: bool = True
    """Give the CBF term the simulated transitions of every refinement check that stays
    collision-free (see sncbf_mj/sncbf/train.py)."""
    paper_refinement: bool = False
    """The paper's procedure exactly: overrides the five settings around it with
    refine_horizon 1, data_policies goal_seeking,potential_field, refine_pre_contact 0,
    no refine_transitions and ego_lead 0."""
    ego_lead: int = 1
    """1: pair each ego state with the pedestrian history one control period older, the
    pair the online controller scores (sncbf_mj/sncbf/data.py); 0: synchronous pairs,
    as in the paper."""
    cbf_weight: float = 1.0
    """Weight of the CBF-condition term (the paper weighs all three terms 1)."""
    pedestrians_see_robot: bool = False
    """ORCA pedestrians avoid the robot in the training scene."""
    resume: bool = False
    """Continue from the run folder's resume.pt."""
    out: str = ""
    """Final checkpoint path; default checkpoints/sncbf_<robot>_p<N>.pt for seed 0,
    checkpoints/sncbf_<robot>_p<N>_s<seed>.pt for other seeds (see default_checkpoint)."""
    run_dir: str = ""
    """Run folder; default results/sncbf/<robot>_p<N>_s<seed>."""
    dynamics: str = ""
    """Dynamics checkpoint; default checkpoints/dynamics_<robot>.pt."""
    progress: bool = True


# the library's defaults are the paper's procedure
PAPER_REFINEMENT = dict(refine_horizon=TrainConfig.refine_horizon,
                        refine_pre_contact=TrainConfig.refine_pre_contact,
                        refine_transitions=TrainConfig.refine_transitions,
                        data_policies=",".join(DataConfig.policies),
                        ego_lead=DataConfig.ego_lead)


def default_checkpoint(robot: str, pedestrians: int, seed: int) -> Path:
    """Where a training run writes by default: seed 0 keeps the plain name."""
    suffix = "" if seed == 0 else f"_s{seed}"
    return REPO_DIR / "checkpoints" / f"sncbf_{robot}_p{pedestrians}{suffix}.pt"


def main(a: Args) -> dict:
    t0 = time.perf_counter()
    if a.paper_refinement:
        a = dataclasses.replace(a, **PAPER_REFINEMENT)
    torch.manual_seed(a.seed)
    run = Path(a.run_dir) if a.run_dir else RESULTS_DIR / "sncbf" / f"{a.robot}_p{a.pedestrians}_s{a.seed}"
    out = Path(a.out) if a.out else default_checkpoint(a.robot, a.pedestrians, a.seed)
    dyn_path = Path(a.dynamics) if a.dynamics else REPO_DIR / "checkpoints" / f"dynamics_{a.robot}.pt"
    dynamics, dyn_meta = load_dynamics(dyn_path, robot=a.robot)

    dcfg = DataConfig(robot=a.robot, pedestrians=a.pedestrians, episodes=a.episodes,
                      history_len=a.history_len, seed=a.seed,
                      pedestrians_see_robot=a.pedestrians_see_robot, ego_lead=a.ego_lead,
                      policies=tuple(p.strip() for p in a.data_policies.split(",")))
    env = make_env(dcfg)
    pairs, worlds = collect_pairs(dcfg, env, progress=a.progress, dynamics=dynamics)
    timing = {"data_s": time.perf_counter() - t0}
    rng = np.random.default_rng(a.seed)
    held_eps = rng.choice(a.episodes, max(1, a.episodes // 5), replace=False)
    held_mask = np.isin(pairs.episode, held_eps)
    held, train_pairs = pairs.subset(held_mask), pairs.subset(~held_mask)
    balance = {"all": pairs.class_balance(), "held_out": held.class_balance()}
    print(f"class balance: {balance['all']}")

    tcfg = TrainConfig(epochs=a.epochs, refine_rounds=a.refine_rounds, ego_lead=a.ego_lead,
                       refine_invariance=a.refine_invariance,
                       refine_horizon=a.refine_horizon,
                       refine_transitions=a.refine_transitions,
                       refine_pre_contact=a.refine_pre_contact,
                       refine_epochs=a.refine_epochs, lr_final=a.lr_final, refine_candidates=a.refine_candidates,
                       seed=a.seed,
                       loss=LossConfig(gamma=a.gamma, kappa=a.kappa, dt=env.config.control_dt,
                                       weights=(1.0, 1.0, a.cbf_weight)))
    data = PairTensors(train_pairs)  # held-out episodes never reach training
    model = SNCBF(env.robot.state_dim, a.history_len, SNCBFConfig())
    model.set_ego_normalisation(data.x)
    trainer = Trainer(model, data, tcfg)
    resume_path = run / "resume.pt"
    stage = {"phase1": False, "rounds": 0, "stopped": False}
    if a.resume and resume_path.is_file():
        saved = torch.load(resume_path, map_location="cpu", weights_only=False)
        trainer.restore(saved["trainer"])
        # on-policy pairs of earlier rounds stay in the tensors as training data, but
        # their world states are gone, so only the nominal pairs remain candidates
        trainer.pair_rows = trainer.pair_rows[:len(train_pairs)]
        data.__dict__.update(saved["tensors"])
        stage = saved["stage"]
        print(f"resumed from {resume_path}: {stage}")

    def save_resume():
        buf = io.BytesIO()
        torch.save({"trainer": trainer.snapshot(), "tensors": dict(data.__dict__),
                    "stage": dict(stage), "args": dataclasses.asdict(a)}, buf)
        write_atomic(resume_path, buf.getvalue())

    if not stage["phase1"]:
        t1 = time.perf_counter()
        trainer.train_epochs(tcfg.epochs, "initial", a.progress)
        timing["phase1_s"] = time.perf_counter() - t1
        stage["phase1"] = True
        save_resume()
    before = quality(model, held, tcfg.loss)
    if stage["rounds"] == 0:
        stage["quality_before"] = before
    print(f"held-out quality after phase 1: {stage.get('quality_before', before)}")

    onpolicy_rng = np.random.default_rng([a.seed, 1])
    t2 = time.perf_counter()
    while not stage["stopped"] and stage["rounds"] < tcfg.refine_rounds:
        if a.onpolicy_episodes:
            ctrl = SNCBFController(env.robot, dynamics, model, SNCBFControllerConfig(
                b_clip=a.gamma), torch.Generator().manual_seed(a.seed + stage["rounds"]))
            new, new_worlds = collect_pairs(
                dcfg, env, a.progress, policy=lambda ep, r: (lambda obs: ctrl.decide(obs).action),
                episodes=a.onpolicy_episodes, rng=onpolicy_rng,
                episode_offset=a.episodes + stage["rounds"] * a.onpolicy_episodes,
                desc="on-policy data")
            train_pairs = train_pairs.concat(new, len(worlds))
            worlds = worlds + new_worlds
            trainer.add_pairs(new)
            print(f"on-policy round {stage['rounds'] + 1}: {new.class_balance()}")
        entry = trainer.refine_round(env, dynamics, train_pairs, worlds, a.progress)
        print(f"refinement round {entry['round']}: {entry}")
        trainer.train_epochs(tcfg.refine_epochs, f"refine{entry['round']}", a.progress)
        stage["rounds"] += 1
        log = trainer.refine_log
        counts = [e["new_unsafe"] for e in log]
        since_best = len(counts) - 1 - int(np.argmin(counts))
        if entry["new_unsafe"] == 0 or since_best >= a.refine_patience:
            stage["stopped"] = True
        save_resume()
    timing["phase2_s"] = time.perf_counter() - t2
    after = quality(model, held, tcfg.loss)
    print(f"held-out quality after refinement: {after}")

    plot_learning(run / "learning.png", trainer.history)
    rows = trainer.history
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=list(rows[0]))
    w.writeheader()
    w.writerows(rows)
    write_atomic(run / "learning.csv", buf.getvalue().encode())
    plot_landscape(run / "landscape.png", model, held, worlds, env, b_clip=a.gamma)

    wall = time.perf_counter() - t0
    report = {"robot": a.robot, "pedestrians": a.pedestrians, "seed": a.seed,
              "parameters": model.n_parameters(), "class_balance": balance,
              "refinement": trainer.refine_log,
              "quality_before_refinement": stage.get("quality_before", before),
              "quality_after_refinement": after, "wall_s": wall, "timing_s": timing,
              "dynamics_checkpoint": str(dyn_path), "dynamics_git": dyn_meta.get("git"),
              "args": dataclasses.asdict(a), "git": git_hash()}
    save_sncbf(out, model, a.robot, extra={k: v for k, v in report.items()})
    write_json_atomic(run / "report.json", report)
    print(f"wrote {out} and {run}/ in {wall:.0f} s")
    return report


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__.splitlines()[0])


if __name__ == "__main__":
    main(parse_args())
