"""CrowdNav's invisible-robot benchmark (Chen et al. 2019), on MuJoCo physics.

    python -m experiments.crowdnav_benchmark                 # 100 test cases (the floor: 10)
    python -m experiments.crowdnav_benchmark --full          # all 500 cases, 5/10/20 humans

CrowdNav's test cases (seeds 1000-1499, circle crossing, blind ORCA humans, a holonomic
robot of radius 0.3 m at 1 m/s, 0.25 s steps: scenarios.crowdnav) at 5 humans and, by
the same generator, at 10 and 20. Rows: the ORCA robot (CrowdNav's "ORCA" row), the
nominal goal-seeker, S-PFM and SN-CBF (learned dynamics of the holonomic robot at
0.25 s; the barrier trained in this scene on training seeds, never on test cases), and
the privileged planner as the floor (not a method). Each episode is scored by MuJoCo
contact (this project's collisions) and by CrowdNav's own geometric test
(evaluation.crowdnav_episodes). Writes results/crowdnav/<name>/: episodes.csv,
summary.json (provenance), table.txt (CrowdNav's form, the published rows beside).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.common.validation import check_int
from sncbf_mj.common.provenance import provenance
from sncbf_mj.controllers.compositions import PAPER, ROW_LEGEND, composed, planner_alone
from sncbf_mj.evaluation.crowdnav_episodes import crowdnav_episode, crowdnav_summary
from sncbf_mj.evaluation.executors import get_executor
from sncbf_mj.evaluation.report import FLOOR_LABEL
from sncbf_mj.evaluation.specs import ControllerSpec
from sncbf_mj.evaluation.stats import binomial_interval, paired_failures
from sncbf_mj.scenarios.crowdnav import (TEST_SEEDS, VAL_SEEDS, CaseUnplaceable, CrowdNavConfig,
                                         CrowdNavEnv)

ROWS = ("orca_robot", "nominal", "spfm", "sncbf", "planner_alone", "sncbf_paper", "sncbf_ensemble",
        "floor")
"""sncbf: the SN-CBF filter over the deployed planner (controllers.compositions.DEPLOYED,
the composition every crowd benchmark deploys); planner_alone: that planner with no
barrier; sncbf_paper: the paper's controller (feasible iff B > 0, the nearest goal, a
control failure when nothing is feasible); sncbf_ensemble: sncbf on three barriers
trained with seeds 0, 1, 2."""
PAIRED = (("sncbf", "planner_alone"), ("sncbf", "sncbf_paper"))
"""Rows compared on the same cases with the exact McNemar test, where both ran."""
PUBLISHED = {  # Chen et al. 2019, Table I (5 humans, invisible robot): success, collision, time
    "ORCA (published)": (0.43, 0.57, 10.86),
    "CADRL (published)": (0.78, 0.22, 10.80),
    "LSTM-RL (published)": (0.95, 0.03, 11.82),
    "SARL (published)": (1.00, 0.00, 10.55),
}
SPLITS = {"test": TEST_SEEDS, "val": VAL_SEEDS}
UNPLACEABLE = "unplaceable"
"""Outcome of a case the generator cannot place at this many humans (scenarios.crowdnav)."""
DYNAMICS = REPO_DIR / "checkpoints" / "dynamics_holonomic.pt"
BARRIER = REPO_DIR / "checkpoints" / "sncbf_holonomic_crowdnav_p5.pt"
ENSEMBLE = [BARRIER] + [REPO_DIR / "checkpoints" / f"sncbf_holonomic_crowdnav_p5_s{s}.pt"
                        for s in (1, 2)]
FLOOR = {"grid": 9, "horizon": 8}
"""The floor's plans: 9 speeds x 9 directions, 2 s (8 steps of 0.25 s) ahead."""


def controller_spec(name: str, overrides: str = "", composition: str = "deployed",
                    barrier: str = "") -> ControllerSpec:
    """Row `name`; composition: the SN-CBF rows' composition (Args.composition), overrides:
    JSON changes to it (Args.overrides); barrier: comma-separated checkpoints the sncbf,
    sncbf_paper and planner_alone rows deploy instead of BARRIER (Args.barrier)."""
    if name in ("spfm", "sncbf", "sncbf_paper", "planner_alone") and not DYNAMICS.is_file():
        raise ValueError(f"--controllers {name}: no learned dynamics at {DYNAMICS}; fit them with "
                         "`python -m experiments.fit_dynamics --robot holonomic --control-dt 0.25`")
    if name in ("sncbf", "sncbf_paper", "sncbf_ensemble"):
        paths = (ENSEMBLE if name == "sncbf_ensemble" else
                 [Path(p) for p in barrier.split(",")] if barrier else [BARRIER])
        for seed, path in enumerate(paths):
            if not path.is_file() and barrier:
                raise ValueError(f"--barrier: no checkpoint at {path}")
            if not path.is_file():
                raise ValueError(f"--controllers {name}: no barrier at {path}; train it with "
                                 "`python -m experiments.train_sncbf --robot holonomic --arena "
                                 f"crowdnav --pedestrians 5 --episodes 600 --seed {seed}` or drop "
                                 f"{name} from --controllers")
        config = PAPER if name == "sncbf_paper" else composed(composition, overrides)
        return ControllerSpec("sncbf", {"dynamics": str(DYNAMICS),
                                        "barrier": ",".join(map(str, paths)), "config": config},
                              label=name)
    if name == "planner_alone":
        spec = controller_spec("sncbf", overrides, composition, barrier)
        return ControllerSpec("sncbf", {**spec.settings,
                                        "config": planner_alone(spec.settings["config"])},
                              label=name)
    if name == "spfm":
        return ControllerSpec("spfm", {"dynamics": str(DYNAMICS)})
    if name == "floor":
        return ControllerSpec("privileged_planner", FLOOR, label=FLOOR_LABEL)
    if name in ("orca_robot", "nominal"):
        return ControllerSpec(name)
    raise ValueError(f"--controllers: unknown row {name!r}; choose from {ROWS}")


@dataclass(frozen=True)
class Job:
    humans: int
    controller: ControllerSpec
    seeds: tuple[int, ...]
    seed: int
    """Offset of the controllers' sampling generators (case seed + seed)."""


def run_job(job: Job) -> list[dict]:
    """Pure: the same job gives the same rows."""
    import torch
    import sncbf_mj  # noqa: F401  (GL backend before mujoco, in a fresh worker)
    torch.set_num_threads(1)
    env = CrowdNavEnv(CrowdNavConfig(humans=job.humans,
                                     history_len=job.controller.history_len("holonomic")))
    rows = []
    for s in job.seeds:
        t0 = time.perf_counter()
        try:
            row = crowdnav_episode(env, job.controller.build(env, s + job.seed), s)
        except CaseUnplaceable:  # kept as a row, left out of the rates, counted in the table
            row = {"seed": s, "case": s - 1000 if s >= 1000 else s, "steps": 0, "outcome": UNPLACEABLE,
                   "time": float("nan"), "success": False, "segment_outcome": UNPLACEABLE,
                   "segment_time": float("nan"), "segment_success": False,
                   "min_clearance": float("nan"), "min_segment_distance": float("nan")}
        rows.append({"humans": job.humans, "controller": job.controller.row_name, **row,
                     "wall_s": time.perf_counter() - t0})
    return rows


@dataclass(frozen=True)
class Args:
    humans: tuple[int, ...] = (5, 10, 20)
    controllers: tuple[str, ...] = ("orca_robot", "nominal", "spfm", "sncbf", "planner_alone",
                                    "sncbf_paper", "floor")
    """Rows, from orca_robot nominal spfm sncbf planner_alone sncbf_paper sncbf_ensemble
    floor (rows without a checkpoint are an error)."""
    cases: int = 100
    """Cases 0 .. cases-1 of the split; --full: all 500 test cases."""
    split: str = "test"
    """"test": CrowdNav's 500 test cases (seeds 1000-1499); "val": its 100 validation
    cases (seeds 0-99), where settings are chosen."""
    composition: str = "deployed"
    """The composition of the sncbf, planner_alone and sncbf_ensemble rows
    (controllers.compositions.COMPOSITIONS: deployed, the filter over the planner; paper,
    the paper's controller), before --overrides."""
    overrides: str = ""
    """JSON changes to that composition (controllers.sncbf.SNCBFConfig fields), e.g.
    '{"filter": {"tier": "margin", "margin": 1.0}}'."""
    barrier: str = ""
    """SN-CBF checkpoint(s) the sncbf, sncbf_paper and planner_alone rows deploy instead of
    the shipped draw 0 (comma-separated: their ensemble, mean B)."""
    floor_cases: int = 10
    """Cases the floor row runs (it simulates 81 plans 2 s ahead when the nominal plan
    conflicts); --full: 500."""
    full: bool = False
    seed: int = 0
    """Offset of the controllers' sampling seeds (the cases are CrowdNav's, fixed)."""
    workers: int = 2
    executor: str = "local"
    name: str = ""
    """Run folder name under the root (default: "full" or "default")."""
    root: str = ""
    """Folder of run folders (default: results/crowdnav)."""
    progress: bool = True

    def __post_init__(self):
        if self.split not in SPLITS:
            raise ValueError(f"--split {self.split!r}: choose one of {sorted(SPLITS)}")
        check_int("--cases", self.cases, low=1, high=len(SPLITS[self.split]))
        check_int("--floor-cases", self.floor_cases, low=0, high=len(TEST_SEEDS))
        check_int("--workers", self.workers, low=1)
        check_int("--seed", self.seed, low=0)
        for n in self.humans:
            check_int("--humans", n, low=1, high=40)
        bad = [c for c in self.controllers if c not in ROWS]
        if bad:
            raise ValueError(f"--controllers: {bad} unknown; choose from {ROWS}")
        get_executor(self.executor)
        composed(self.composition, self.overrides)


def build_jobs(a: Args, chunk: int = 25) -> list[Job]:
    jobs = []
    for n in a.humans:
        for c in a.controllers:
            spec = controller_spec(c, a.overrides, a.composition, a.barrier)
            seeds = SPLITS[a.split][:a.floor_cases if c == "floor" else a.cases]
            jobs += [Job(n, spec, tuple(seeds[i:i + chunk]), a.seed)
                     for i in range(0, len(seeds), chunk)]
    return jobs


def summarise(rows: list[dict]) -> dict:
    out: dict = {}
    for n in sorted({r["humans"] for r in rows}):
        out[n] = {}
        for c in dict.fromkeys(r["controller"] for r in rows if r["humans"] == n):
            every = [r for r in rows if r["humans"] == n and r["controller"] == c]
            sub = [r for r in every if r["outcome"] != UNPLACEABLE]
            contact, segment = crowdnav_summary(sub, "contact"), crowdnav_summary(sub, "segment")
            k = sum(r["outcome"] == "collision" for r in sub)
            contact["collision_95ci"] = binomial_interval(k, len(sub))
            out[n][c] = {"contact": contact, "segment": segment,
                         "split": "test" if every[0]["seed"] >= 1000 else "val",
                         "unplaceable_cases": len(every) - len(sub)}
    return out


def paired_tests(rows: list[dict]) -> list[dict]:
    """Per crowd size, each pair of PAIRED rows on the cases both ran (by contact)."""
    out = []
    for n in sorted({r["humans"] for r in rows}):
        sub = [{"controller": r["controller"], "seed": 0, "episode": r["seed"],
                "success": r["success"]} for r in rows
               if r["humans"] == n and r["outcome"] != UNPLACEABLE]
        names = {r["controller"] for r in sub}
        out += [{"humans": n, **paired_failures(sub, a, b)} for a, b in PAIRED
                if a in names and b in names]
    return out


def text_table(summary: dict, paired: list[dict] = (), composition: str = "deployed",
               overrides: str = "") -> str:
    lines = []
    for n, rows in summary.items():
        lines.append(f"\n{n} humans: success / collision / timeout / navigation time [s]"
                     " (by MuJoCo contact | by CrowdNav's segment test)")
        for c, s in rows.items():
            a, b = s["contact"], s["segment"]
            lines.append(f"{c:<20} {a['success']:.3f} / {a['collision']:.3f} / {a['timeout']:.3f} / "
                         f"{a['navigation_time_s']:5.2f}   |   {b['success']:.3f} / {b['collision']:.3f}"
                         f" / {b['timeout']:.3f} / {b['navigation_time_s']:5.2f}   ({a['episodes']} cases"
                         + (f"; {s['unplaceable_cases']} unplaceable, left out)" if s["unplaceable_cases"]
                            else ")"))
        if n == 5 and rows and next(iter(rows.values()))["split"] == "test":
            for c, (succ, coll, t) in PUBLISHED.items():
                lines.append(f"{c:<20} {succ:.3f} / {coll:.3f} / {max(0.0, 1 - succ - coll):.3f}"
                             f" / {t:5.2f}")
    for p in paired:
        lines.append(f"\n{p['humans']} humans: {p['first']} vs {p['second']} failures "
                     f"{p['failures'][0]} vs {p['failures'][1]} of {p['episodes']} (only "
                     f"{p['first']} {p['only_first_fails']}, only {p['second']} "
                     f"{p['only_second_fails']}), exact McNemar p = {p['exact_mcnemar_p']:.2g}")
    lines.append(f"\n{ROW_LEGEND}; {FLOOR_LABEL}: true-simulator look-ahead, not a method")
    if composition != "deployed" or overrides:
        lines.append(f"here the sncbf, planner_alone and sncbf_ensemble rows run the composition "
                     f"{composition!r}" + (f" with the overrides {overrides}" if overrides else ""))
    return "\n".join(lines)


def main(a: Args) -> dict:
    if a.full:
        a = dataclasses.replace(a, split="test", cases=len(TEST_SEEDS),
                                floor_cases=len(TEST_SEEDS), full=False, name=a.name or "full")
    t0 = time.perf_counter()
    jobs = build_jobs(a)
    run = (Path(a.root) if a.root else RESULTS_DIR / "crowdnav") / (a.name or "default")
    with StagedRun(run, "--name") as stage:
        parts = {}
        from tqdm import tqdm
        bar = tqdm(total=len(jobs), desc="crowdnav jobs", disable=not a.progress)
        for i, rows in get_executor(a.executor)(run_job, jobs, a.workers, ""):
            parts[i] = rows
            bar.update()
        bar.close()
        rows = [r for i in sorted(parts) for r in parts[i]]
        summary = summarise(rows)
        paired = paired_tests(rows)
        text = text_table(summary, paired, a.composition, a.overrides)
        write_csv_atomic(stage.dir / "episodes.csv", rows)
        result = {"experiment": "crowdnav_benchmark", "summary": summary, "paired_tests": paired,
                  "published": PUBLISHED, "args": dataclasses.asdict(a), "git": git_hash(),
                  "controllers": {j.controller.row_name: dataclasses.asdict(j.controller)
                                  for j in jobs},
                  "scenario": dataclasses.asdict(CrowdNavConfig()),
                  "wall_s": time.perf_counter() - t0}
        result["provenance"] = provenance("experiments.crowdnav_benchmark", a, result)
        write_json_atomic(stage.dir / "summary.json", result)
        write_atomic(stage.dir / "table.txt", (text + "\n").encode())
    print(f"{text}\nwrote {run}/ in {result['wall_s']:.0f} s")
    return result


if __name__ == "__main__":
    run_command(main, parse_dataclass(Args, None, __doc__))