"""Every registered controller on the same episodes, for one robot (paper Sec. VII).

    python -m experiments.baselines --robot car [--episodes 10] [--smpc-grid]

The scene is the training density: 6 ORCA pedestrians in an 8 m x 8 m room. Rows:
SN-CBF (when a barrier exists for the robot: the filter over the deployed planner,
controllers.compositions.DEPLOYED, unless --composition), planner alone (that planner, no
barrier), the paper's controller, S-PFM, G-PFM (marked: it uses analytic dynamics), S-MPC (at --smpc-depth x --smpc-branching), the nominal goal-seeker, and the
privileged planner as the floor. Every controller meets the same episodes (seed s,
episode e -> reset seed 100000 s + e). --smpc-grid also runs S-MPC over the paper's
d in {1, 2, 3} x b in {8, 16, 32} and reports each setting's failure rate and its cost
per control step. Writes results/baselines/<robot>/ (episodes.csv, summary.json,
table.txt) in one piece.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.common.validation import check_int
from sncbf_mj.common.provenance import provenance
from sncbf_mj.controllers.sampling_mpc import BRANCHINGS, DEPTHS
from sncbf_mj.controllers.compositions import PAPER, ROW_LEGEND, composition, planner_alone
from sncbf_mj.evaluation.report import ANALYTIC_MARK, FLOOR_LABEL, table
from sncbf_mj.evaluation.runner import evaluate, summarise_rows
from sncbf_mj.evaluation.specs import ControllerSpec, EvalProtocol, ScenarioSpec
from sncbf_mj.evaluation.stats import paired_failures
from sncbf_mj.robots import NAVIGATION_ROBOTS


@dataclass(frozen=True)
class Args:
    robot: str = "car"
    """One of sncbf_mj.robots.ROBOTS."""
    seed: int = 0
    """First evaluation seed; seeds are seed .. seed + seeds - 1."""
    seeds: int = 5
    episodes: int = 6
    """Episodes per seed and controller."""
    pedestrians: int = 6
    room_half_size: float = 4.0
    """[m] half the side of the room."""
    barrier: str = ""
    """SN-CBF checkpoint(s); default checkpoints/sncbf_<robot>_p6.pt when it exists."""
    composition: str = "deployed"
    """SN-CBF's composition (controllers.compositions.COMPOSITIONS)."""
    smpc_depth: int = 2
    smpc_branching: int = 16
    smpc_grid: bool = False
    """Also run S-MPC over the paper's depth x branching grid (Fig. 6, plot 4)."""
    floor: bool = True
    """Add the privileged planner's floor row (slow: it simulates the true world ahead)."""
    workers: int = 2
    out: str = ""
    """Run folder; default results/baselines/<robot>."""
    progress: bool = True

    def __post_init__(self):
        if self.robot not in NAVIGATION_ROBOTS:
            raise ValueError(f"--robot {self.robot!r} is not a robot; choose one of {sorted(NAVIGATION_ROBOTS)}")
        for name in ("seeds", "episodes", "pedestrians", "workers"):
            check_int(f"--{name}", getattr(self, name), low=1)
        check_int("--seed", self.seed, low=0)
        composition(self.composition)


def controller_specs(a: Args) -> tuple[list[ControllerSpec], list[str]]:
    """The rows to run and notes about rows left out."""
    dyn = str(REPO_DIR / "checkpoints" / f"dynamics_{a.robot}.pt")
    barrier = a.barrier or str(REPO_DIR / "checkpoints" / f"sncbf_{a.robot}_p6.pt")
    specs, notes = [], []
    if a.barrier or Path(barrier).is_file():
        config = composition(a.composition)
        specs += [ControllerSpec("sncbf", {"dynamics": dyn, "barrier": barrier, "config": config}),
                  ControllerSpec("sncbf", {"dynamics": dyn, "barrier": barrier,
                                           "config": planner_alone(config)}, label="planner_alone"),
                  ControllerSpec("sncbf", {"dynamics": dyn, "barrier": barrier, "config": PAPER},
                                 label="sncbf_paper")]
    else:
        notes.append(f"no SN-CBF row: {barrier} does not exist; train it with `python -m "
                     f"experiments.train_sncbf --robot {a.robot} --pedestrians 6`")
    specs += [ControllerSpec("spfm", {"dynamics": dyn}),
              ControllerSpec("gpfm", label="gpfm" + ANALYTIC_MARK),
              ControllerSpec("smpc", {"dynamics": dyn, "depth": a.smpc_depth,
                                      "branching": a.smpc_branching},
                             label=f"smpc d{a.smpc_depth} b{a.smpc_branching}"),
              ControllerSpec("nominal")]
    if a.smpc_grid:
        specs += [ControllerSpec("smpc", {"dynamics": dyn, "depth": d, "branching": b},
                                 label=f"smpc d{d} b{b}")
                  for d in DEPTHS for b in BRANCHINGS if (d, b) != (a.smpc_depth, a.smpc_branching)]
    if a.floor:
        specs.append(ControllerSpec("privileged_planner", label=FLOOR_LABEL))
    return specs, notes


@torch.no_grad()
def step_cost_ms(scenario: ScenarioSpec, spec: ControllerSpec, steps: int = 30) -> float:
    """Median wall time [ms] of one decision on a running episode (one thread)."""
    env = scenario.make(spec.history_len(scenario.robot))
    ctrl = spec.build(env, 0)
    obs = env.reset(seed=0)
    ctrl.reset(obs.ego)
    times = []
    for _ in range(steps):
        t = time.perf_counter()
        d = ctrl.decide(obs)
        times.append(time.perf_counter() - t)
        obs, info = env.step(d.action)
        if info.collision or info.goal_reached or info.timeout:
            obs = env.reset(seed=len(times))
            ctrl.reset(obs.ego)
    return 1e3 * float(np.median(times))


def main(a: Args) -> dict:
    t0 = time.perf_counter()
    torch.set_num_threads(1)
    run = Path(a.out) if a.out else RESULTS_DIR / "baselines" / a.robot
    scenario = ScenarioSpec(robot=a.robot, pedestrians=a.pedestrians, arena_half_size=a.room_half_size)
    protocol = EvalProtocol(seeds=tuple(range(a.seed, a.seed + a.seeds)),
                            episodes_per_seed=a.episodes, workers=a.workers)
    specs, notes = controller_specs(a)
    with StagedRun(run, "--out") as stage:
        for c in specs:  # fail fast on a missing or mismatched checkpoint
            c.build(scenario.make(c.history_len(a.robot)), 0)
        rows = evaluate(scenario, specs, protocol, progress=a.progress)
        summary = summarise_rows(rows)
        cost = {c.row_name: step_cost_ms(scenario, c) for c in specs}
        write_csv_atomic(stage.dir / "episodes.csv", rows)
        names = {c.row_name for c in specs}
        paired = ([paired_failures(rows, "sncbf", "planner_alone")]
                  if {"sncbf", "planner_alone"} <= names else [])
        text = table(summary, paired, ROW_LEGEND) + "\n" + "\n".join(
            [f"decision cost (median ms, one thread): " + ", ".join(f"{k} {v:.1f}" for k, v in cost.items())]
            + notes)
        result = {"experiment": "baselines", "summary": summary, "paired": paired,
                  "decision_ms": cost,
                  "notes": notes, "scenario": dataclasses.asdict(scenario),
                  "protocol": dataclasses.asdict(protocol),
                  "controllers": [dataclasses.asdict(c) for c in specs],
                  "args": dataclasses.asdict(a), "git": git_hash(), "wall_s": time.perf_counter() - t0}
        result["provenance"] = provenance("experiments.baselines", a, result)
        write_json_atomic(stage.dir / "summary.json", result)
        write_atomic(stage.dir / "table.txt", (text + "\n").encode())
    print(f"\nBaselines, {a.robot} among {a.pedestrians} pedestrians, {a.seeds} seeds x "
          f"{a.episodes} episodes\n{text}\nwrote {run}/ in {result['wall_s']:.0f} s")
    return result


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())