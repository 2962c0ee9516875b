"""The density study (paper Fig. 5): four robots, 1x to 100x the training density.

    python -m experiments.density_study                      # small grid, ~4 min on 2 cores
    python -m experiments.density_study --full --seed 10     # paper scale: 5 seeds x 50 episodes
    python -m experiments.density_study --robots car dubins --densities 6 60 600 \\
        --controllers sncbf spfm --executor ray [--address auto]

Every robot drives through the "crossing" arena (scenarios.arenas: a 27 m square,
routes of 6-14 m in its centre, pedestrians shuttling across the route) at each of
6, 12, 30, 60, 120, 360 and 600 pedestrians. Every controller meets the same episodes
(seed s, episode e -> reset seed 100000 s + e). The barriers were trained among 6
pedestrians in this arena (`python -m experiments.train_sncbf --robot R --arena
crossing --episodes 1000`) and are never retrained per density; so were the PPO
policies (`python -m experiments.train_ppo --robot R`) of the ppo and sncbf_ppo rows
(SN-CBF with PPO as its nominal policy, paper Fig. 6 plot 2: fig6_ppo.png).

Jobs are (robot, density, controller, seed, episodes) and run on the local process pool
or on Ray (evaluation.executors). Each finished job is kept in results/density_study/jobs/
under a hash of its settings and checkpoints, so a killed sweep, run again, resumes with
the jobs it has. The run folder results/density_study/<name>/ (episodes.csv,
summary.json with provenance, table.txt, fig5.png) appears in one piece at the end.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.common.validation import check_int
from sncbf_mj.common.provenance import provenance
from sncbf_mj.controllers.compositions import PAPER, ROW_LEGEND, deployed_with, planner_alone
from sncbf_mj.evaluation.executors import get_executor
from sncbf_mj.evaluation.report import ANALYTIC_MARK, FLOOR_LABEL
from sncbf_mj.evaluation.runner import summarise_rows
from sncbf_mj.evaluation.stats import paired_failures
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
from sncbf_mj.evaluation.sweep import JobStore, SweepJob, run_sweep
from sncbf_mj.render.plots import plot_density_study
from sncbf_mj.robots import NAVIGATION_ROBOTS, PAPER_ROBOTS
from sncbf_mj.scenarios.arenas import DENSITIES, get_arena

ARENA = "crossing"
STUDY_CONTROLLERS = ("sncbf", "planner_alone", "sncbf_paper", "bmacbf", "spfm", "gpfm", "smpc",
                     "nominal", "floor", "ppo", "sncbf_ppo")
"""Row names of the study (--full runs them all): sncbf is the SN-CBF filter over the
deployed planner (controllers.compositions.DEPLOYED), planner_alone the same planner
with no barrier, sncbf_paper the paper's controller (the filter over the goal-distance
ranking); "floor" is the privileged planner (not a method)."""
OPTIONAL_CONTROLLERS = ()
KNOWN_CONTROLLERS = STUDY_CONTROLLERS + OPTIONAL_CONTROLLERS
SMPC_BEST = {"depth": 3, "branching": 32}
"""S-MPC's best setting on the twin's episodes (docs/baselines.md, seeds 0-4)."""
SECONDS_PER_DECISION = {"sncbf": 0.018, "planner_alone": 0.012, "sncbf_paper": 0.004,
                        "bmacbf": 0.018, "spfm": 0.001, "gpfm": 0.0003,
                        "smpc": 0.06, "nominal": 0.0002, "floor": 0.02, "ppo": 0.0004,
                        "sncbf_ppo": 0.002}
"""[s] rough cost of one decision here (one thread; the floor's: it simulates its 36
plans only when the nominal plan conflicts), calibrated on the measured job costs at 6
pedestrians, for the wall-time estimate of jobs the store has no measurement for."""


def barrier_path(robot: str, model: str = "sncbf", draw: int = 0) -> Path:
    """The robot's barrier trained among 6 pedestrians in the arena (model: sncbf or
    bmacbf); draw 0 is the shipped one, draw S > 0 the one trained with --seed S."""
    suffix = f"_s{draw}" if draw else ""
    return REPO_DIR / "checkpoints" / f"{model}_{robot}_{ARENA}_p6{suffix}.pt"


def ppo_path(robot: str) -> Path:
    """The robot's PPO policy trained among 6 pedestrians in the arena."""
    return REPO_DIR / "checkpoints" / f"ppo_{robot}_{ARENA}_p6.zip"


def controller_spec(name: str, robot: str, overrides: str = "", draw: int = 0) -> ControllerSpec:
    """The study's row `name` for `robot`; a missing checkpoint is an error naming the fix.
    overrides: JSON changes to the deployed composition (Args.overrides); draw: the
    barriers' training draw (Args.draw)."""
    deployed = deployed_with(overrides)
    dyn = REPO_DIR / "checkpoints" / f"dynamics_{robot}.pt"
    if name in ("sncbf", "bmacbf", "spfm", "smpc", "sncbf_ppo") and not dyn.is_file():
        raise ValueError(f"--controllers {name}: no learned dynamics at {dyn}; fit them with "
                         f"`python -m experiments.fit_dynamics --robot {robot}`")
    if name in ("sncbf", "planner_alone", "sncbf_paper", "bmacbf"):
        # the same composition deploys both barriers; planner_alone keeps the barrier's
        # history length but never scores it
        barrier = barrier_path(robot, "bmacbf" if name == "bmacbf" else "sncbf", draw)
        if not barrier.is_file():
            raise ValueError(f"--controllers {name}: no barrier for {robot} at {barrier}; train "
                             f"it with `python -m experiments.train_sncbf --robot {robot} "
                             f"--arena {ARENA} --episodes 1000 --model "
                             f"{'bmacbf' if name == 'bmacbf' else 'sncbf'}"
                             + (f" --seed {draw}" if draw else "") + f"`, or drop "
                             f"{robot} from --robots")
        config = {"planner_alone": planner_alone(deployed), "sncbf_paper": PAPER}.get(name, deployed)
        return ControllerSpec("sncbf", {"dynamics": str(dyn), "barrier": str(barrier),
                                        "config": config}, label=name)
    if name in ("ppo", "sncbf_ppo"):
        policy = ppo_path(robot)
        if not policy.is_file():
            raise ValueError(f"--controllers {name}: no PPO policy for {robot} at {policy}; train "
                             f"it with `python -m experiments.train_ppo --robot {robot}`, or drop "
                             f"{robot} from --robots")
        if name == "ppo":
            return ControllerSpec("ppo", {"policy": str(policy)})
        sncbf = controller_spec("sncbf", robot, draw=draw).settings
        return ControllerSpec("sncbf_ppo", {"policy": str(policy), "dynamics": sncbf["dynamics"],
                                            "barrier": sncbf["barrier"], "config": deployed})
    if name == "spfm":
        return ControllerSpec("spfm", {"dynamics": str(dyn)})
    if name == "gpfm":
        return ControllerSpec("gpfm", label="gpfm" + ANALYTIC_MARK)
    if name == "smpc":
        return ControllerSpec("smpc", {"dynamics": str(dyn), **SMPC_BEST},
                              label=f"smpc d{SMPC_BEST['depth']} b{SMPC_BEST['branching']}")
    if name == "nominal":
        return ControllerSpec("nominal")
    if name == "floor":
        return ControllerSpec("privileged_planner", label=FLOOR_LABEL)
    raise ValueError(f"--controllers: unknown row {name!r}; choose from {KNOWN_CONTROLLERS}")


@dataclass(frozen=True)
class Args:
    robots: tuple[str, ...] = ("single_integrator", "double_integrator", "dubins", "car")
    """Robots (sncbf_mj.robots.ROBOTS)."""
    densities: tuple[int, ...] = (6, 30, 60, 120, 600)
    """Pedestrian counts; --full: 6 12 30 60 120 360 600."""
    controllers: tuple[str, ...] = ("sncbf", "bmacbf", "spfm", "gpfm", "nominal")
    """Rows, from sncbf planner_alone sncbf_paper bmacbf spfm gpfm smpc nominal floor ppo
    sncbf_ppo (STUDY_CONTROLLERS); --full: all (ppo and sncbf_ppo for the robots that have
    a PPO checkpoint)."""
    overrides: str = ""
    """JSON changes to the deployed composition of the sncbf, planner_alone, bmacbf and
    sncbf_ppo rows, e.g. '{"planner": {"safety_weight": 1.0}}' (controllers.sncbf.SNCBFConfig)."""
    floor_densities: tuple[int, ...] = (6,)
    """Densities at which the floor row runs (it simulates the true world ahead, 36 plans
    per decision, so its cost grows with the crowd)."""
    draw: int = 0
    """Training draw of the barriers of the sncbf, planner_alone, sncbf_paper, bmacbf and
    sncbf_ppo rows: 0 the shipped <model>_<robot>_crossing_p6.pt, S > 0 the one trained
    with --seed S (<model>_<robot>_crossing_p6_s<S>.pt)."""
    pedestrians_see_robot: bool = False
    """Pedestrians avoid the robot (an ORCA agent to them); default blind, as in training."""
    seed: int = 0
    """First evaluation seed; seeds are seed .. seed + seeds - 1 (headline: --seed 10)."""
    seeds: int = 2
    episodes: int = 5
    """Episodes per seed and job; --full: 50."""
    full: bool = False
    """Paper scale: all robots, densities and rows, 5 seeds x 50 episodes (prints an
    estimate of its wall time first)."""
    executor: str = "local"
    """"local" (process pool) or "ray"."""
    address: str = ""
    """Ray cluster address for --executor ray (empty: a private local Ray)."""
    workers: int = 2
    name: str = ""
    """Run folder name under the root (default: "full" or "default")."""
    root: str = ""
    """Folder of run folders and of the per-job store jobs/ (default: results/density_study)."""
    ppo_where_trained: bool = False
    """Run the ppo and sncbf_ppo rows only for robots with a PPO checkpoint (--full sets
    it); otherwise a missing checkpoint is an error."""
    progress: bool = True

    def __post_init__(self):
        for name in ("seeds", "episodes", "workers"):
            check_int(f"--{name}", getattr(self, name), low=1)
        check_int("--seed", self.seed, low=0)
        check_int("--draw", self.draw, low=0)
        bad = [r for r in self.robots if r not in NAVIGATION_ROBOTS]
        if bad:
            raise ValueError(f"--robots: {bad} are not robots; choose from {sorted(NAVIGATION_ROBOTS)}")
        bad = [c for c in self.controllers if c not in KNOWN_CONTROLLERS]
        if bad:
            raise ValueError(f"--controllers: {bad} unknown; choose from {KNOWN_CONTROLLERS}")
        for n in self.densities + self.floor_densities:
            check_int("--densities", n, low=1)
        get_executor(self.executor)
        deployed_with(self.overrides)

    def resolved(self) -> "Args":
        """--full's grid (keeping any seed and executor settings)."""
        if not self.full:
            return self
        return dataclasses.replace(self, robots=PAPER_ROBOTS, densities=DENSITIES,
                                   controllers=STUDY_CONTROLLERS, seeds=5, episodes=50,
                                   full=False, name=self.name or "full", ppo_where_trained=True)


def build_jobs(a: Args) -> list[SweepJob]:
    jobs = []
    for robot in a.robots:
        rows = [c for c in a.controllers if not (a.ppo_where_trained and c in ("ppo", "sncbf_ppo")
                                                 and not ppo_path(robot).is_file())]
        specs = [(c, controller_spec(c, robot, a.overrides, a.draw)) for c in rows]
        for n in a.densities:
            scenario = ScenarioSpec(robot=robot, pedestrians=n, arena=ARENA,
                                    pedestrians_see_robot=a.pedestrians_see_robot)
            for c, spec in specs:
                if c == "floor" and n not in a.floor_densities:
                    continue
                jobs += [SweepJob(scenario, spec, s, a.episodes)
                         for s in range(a.seed, a.seed + a.seeds)]
    return jobs


def estimate_seconds(a: Args, jobs: list[SweepJob], store: JobStore | None = None) -> float:
    """Wall-time estimate [s] on `a.workers` workers: each job's episodes x its measured
    cost per episode (the same robot, density and row in `store`, from earlier runs),
    else a rough model: decisions x (SECONDS_PER_DECISION + a simulation step)."""
    measured = store.seconds_per_episode() if store is not None else {}
    limit = get_arena(ARENA).time_limit / 0.1
    kind = {}  # row name -> study controller, from the first robot that has the row
    for c in a.controllers:
        for r in a.robots:
            try:
                kind.setdefault(controller_spec(c, r, a.overrides, a.draw).row_name, c)
                break
            except ValueError:  # e.g. no PPO policy for this robot (--full leaves its rows out)
                continue
    total = 0.0
    for j in jobs:
        known = measured.get((j.scenario.robot, j.scenario.pedestrians, j.controller.row_name))
        if known is not None and np.isfinite(known):
            total += j.episodes * known
            continue
        c, n = kind.get(j.controller.row_name, "smpc"), j.scenario.pedestrians
        steps = 0.6 * limit / (1 + n / 20)  # denser crowds end episodes sooner (measured)
        sim = 0.0006 + 1e-5 * n
        per = SECONDS_PER_DECISION[c] * ((1 + n / 60) if c in ("sncbf", "bmacbf", "floor") else 1.0)
        total += j.episodes * steps * (per + sim)
    return total / a.workers


def summarise(rows: list[dict]) -> dict:
    """{robot: {density: per-controller summary}}, plus the mean sensed count."""
    out: dict = {}
    for robot in dict.fromkeys(r["robot"] for r in rows):
        out[robot] = {}
        for n in sorted({r["pedestrians"] for r in rows if r["robot"] == robot}):
            sub = [r for r in rows if r["robot"] == robot and r["pedestrians"] == n]
            out[robot][n] = {"controllers": summarise_rows(sub),
                             "mean_sensed": float(np.nanmean([r["mean_sensed"] for r in sub]))}
    return out


def paired_tests(rows: list[dict]) -> list[dict]:
    """Per robot and density, on the same episodes, with the exact McNemar p: SN-CBF
    against planner alone (what the barrier adds), against the better (fewer failures)
    of S-PFM and G-PFM, and against B-MA-CBF; SN-CBF+PPO against PPO."""
    gpfm = "gpfm" + ANALYTIC_MARK
    out = []
    for robot in dict.fromkeys(r["robot"] for r in rows):
        for n in sorted({r["pedestrians"] for r in rows if r["robot"] == robot}):
            sub = [r for r in rows if r["robot"] == robot and r["pedestrians"] == n]
            names = {r["controller"] for r in sub}
            if {"ppo", "sncbf_ppo"} <= names:
                out.append({"robot": robot, "pedestrians": n, "first": "sncbf_ppo", "rival": "ppo",
                            **paired_failures(sub, "sncbf_ppo", "ppo")})
            if "sncbf" not in names:
                continue
            if "planner_alone" in names:  # what the barrier adds to the planner
                out.append({"robot": robot, "pedestrians": n, "first": "sncbf",
                            "rival": "planner_alone", **paired_failures(sub, "sncbf", "planner_alone")})
            fails = {c: sum(not r["success"] for r in sub if r["controller"] == c) for c in names}
            pfms = [c for c in ("spfm", gpfm) if c in names]
            rivals = ([min(pfms, key=fails.get)] if pfms else []) + (["bmacbf"] if "bmacbf" in names else [])
            for rival in rivals:
                test = paired_failures(sub, "sncbf", rival)
                out.append({"robot": robot, "pedestrians": n, "first": "sncbf", "rival": rival,
                            **test})
    return out


def text_table(summary: dict) -> str:
    lines = []
    for robot, by_n in summary.items():
        ns = list(by_n)
        rows = list(dict.fromkeys(c for n in ns for c in by_n[n]["controllers"]))
        lines.append(f"\n{robot}: failure rate (mean ± std over seeds) by pedestrians")
        lines.append(f"{'controller':<22}" + "".join(f"{n:>14d}" for n in ns))
        for c in rows:
            cells = []
            for n in ns:
                s = by_n[n]["controllers"].get(c)
                cells.append(f"{s['failure_rate']['mean']:.2f} ± {s['failure_rate']['std']:.2f}"
                             if s else "-")
            lines.append(f"{c:<22}" + "".join(f"{x:>14}" for x in cells))
        lines.append(f"{'sensed (mean)':<22}" + "".join(f"{by_n[n]['mean_sensed']:>14.1f}" for n in ns))
    lines.append(f"\n{ROW_LEGEND}; sncbf_ppo: the filter over PPO; {ANALYTIC_MARK.strip()}: "
                 f"uses analytic dynamics; {FLOOR_LABEL}: true-simulator look-ahead, not a "
                 "method; sensed: pedestrians within the robot's fitted sensing radius, mean "
                 "over decisions")
    return "\n".join(lines)


def main(a: Args) -> dict:
    a = a.resolved()
    t0 = time.perf_counter()
    jobs = build_jobs(a)
    root = Path(a.root) if a.root else RESULTS_DIR / "density_study"
    run = root / (a.name or "default")
    store = JobStore(root / "jobs")
    left = [j for j in jobs if not store.path(j).is_file()]
    est = estimate_seconds(a, left, store)
    print(f"density study: {len(jobs)} jobs ({len(jobs) - len(left)} already done), "
          f"{sum(j.episodes for j in jobs)} episodes, {a.workers} workers on {a.executor}; "
          f"estimated {est / 60:.0f} min ({est / 3600:.1f} h) for the rest")
    with StagedRun(run, "--name") as stage:
        rows = run_sweep(jobs, store, a.executor, a.workers, a.address, a.progress)
        summary = summarise(rows)
        paired = paired_tests(rows)
        text = text_table(summary) + "\n\nPaired tests on the same episodes (SN-CBF against planner alone, the better potential field and B-MA-CBF; SN-CBF+PPO against PPO):\n" + "\n".join(
            f"{p['robot']:>18} {p['pedestrians']:4d} {p['first']:<9} vs {p['rival']:<16} failures "
            f"{p['failures'][0]:4d} vs {p['failures'][1]:4d}  (only {p['first']} {p['only_first_fails']}, "
            f"only {p['rival']} {p['only_second_fails']}), exact McNemar p = {p['exact_mcnemar_p']:.2g}"
            for p in paired)
        write_csv_atomic(stage.dir / "episodes.csv", rows)
        checkpoints = sorted({str(v) for j in jobs for v in j.controller.settings.values()
                              if str(v).endswith((".pt", ".zip"))})
        result = {"experiment": "density_study", "arena": ARENA, "summary": summary,
                  "paired_tests": paired,
                  "jobs": len(jobs), "args": dataclasses.asdict(a), "git": git_hash(),
                  "checkpoints": checkpoints, "job_keys": [j.key() for j in jobs],
                  "controllers": {j.controller.row_name: dataclasses.asdict(j.controller)
                                  for j in jobs},
                  "estimate_s": est, "wall_s": time.perf_counter() - t0}
        result["provenance"] = provenance("experiments.density_study", a, result)
        write_json_atomic(stage.dir / "summary.json", result)
        write_atomic(stage.dir / "table.txt", (text + "\n").encode())
        plot_density_study(stage.dir / "fig5.png", rows,
                           [c for c in dict.fromkeys(r["controller"] for r in rows)
                            if c not in ("ppo", "sncbf_ppo")])
        if {"ppo", "sncbf_ppo"} & {r["controller"] for r in rows}:
            plot_density_study(stage.dir / "fig6_ppo.png",
                               [r for r in rows if r["robot"] in {q["robot"] for q in rows
                                                                  if q["controller"] == "ppo"}],
                               ["ppo", "sncbf_ppo", "sncbf"],
                               "PPO, SN-CBF with PPO as nominal, and SN-CBF (paper Fig. 6, plot 2)")
    print(f"{text}\nwrote {run}/ in {result['wall_s']:.0f} s")
    return result


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())