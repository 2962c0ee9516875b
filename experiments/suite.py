"""Bring your own controller: run it on every benchmark, beside the shipped rows.

    python -m experiments.suite --controller examples.cv_mpc:make --quick
    python -m experiments.suite --controller my_pkg.ctrl:make --settings '{"horizon": 8}' --full
    python -m experiments.suite --controller spfm --settings '{"dynamics": "..."}'

The controller is a factory `make(scenario, *, generator, **settings) -> Controller`
(`reset(state)`, `decide(obs) -> Decision`, as controllers.base.Controller), named as
package.module:function, or a registered name. It meets exactly the episodes of the
committed runs in docs/runs/ (same reset seeds, same controller generator seeds), and
those runs' rows (SN-CBF, its ablations, baselines, the floor) are read, not re-run:
    twin      docs/runs/hardware_twin: the car among 6 pedestrians in the 8 m room
    density   docs/runs/density_study: 4 robots at 6 and 60 pedestrians ("crossing")
    crowdnav  docs/runs/crowdnav: CrowdNav's test cases at 5 and 20 humans (holonomic)
    highway   not driven: its actions are highway-env's discrete meta-actions, which a
              navigation controller does not produce (reported as such)
--quick samples the first episode of every seed of every cell (twin: 2 per seed) and
the first 20 CrowdNav cases per crowd; --full is every stored episode (the headline
scale); the default is --quick.

Model-free, or marked: every episode runs with the analytic kinematics
(robots.kinematics.velocity_to_action) made to raise. A controller that calls them is
re-run with them and marked "[analytic]" everywhere, as G-PFM is. An episode whose
controller raises (a NaN or wrong-shaped action included) is recorded with its error,
counted as a failure, and the suite goes on.
Writes results/suite/<name>/ (episodes.csv, leaderboard.md, leaderboard.json,
leaderboard.png), all or nothing; prints the leaderboard.
"""
from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass

from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.common.provenance import provenance
from sncbf_mj.common.validation import check_int
from sncbf_mj.evaluation.executors import get_executor
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
from sncbf_mj.evaluation.stats import exact_mcnemar

RUNS = REPO_DIR / "docs" / "runs"
BENCHMARKS = ("twin", "density", "crowdnav", "highway")
STORED = {"twin": ("hardware_twin",), "density": ("density_study", "density_training"),
          "crowdnav": ("crowdnav",)}
"""Each benchmark's committed runs under docs/runs (several may serve one benchmark, e.g.
a run of more rows at one density beside the headline); a row two runs share appears
once."""
KEYS = {"twin": ("seed", "episode"), "density": ("robot", "pedestrians", "seed", "episode"),
        "crowdnav": ("humans", "seed")}
"""Columns that identify an episode in each benchmark's stored rows."""
CELL = {"twin": (), "density": ("robot", "pedestrians"), "crowdnav": ("humans",)}
"""Columns of a leaderboard cell (a scene at one density)."""
QUICK = {"twin": 2, "density": 1, "crowdnav": 20}
"""--quick: episodes per seed (twin, density) or cases per crowd (CrowdNav)."""
NOT_DRIVEN = {"highway": "not driven: the highway takes highway-env's discrete meta-actions "
                         "(scenarios.meta_actions); a navigation controller gives continuous "
                         "robot actions"}
ANALYTIC = " [analytic]"
USER_ROW = "yours"


@dataclass(frozen=True)
class Args:
    controller: str = ""
    """Your controller: package.module:function (a factory), or a registered name."""
    settings: str = ""
    """JSON object of keyword settings passed to the factory."""
    name: str = ""
    """results/suite/<name> (default: the factory's module, e.g. cv_mpc)."""
    full: bool = False
    """Every stored episode (the studies' headline scale); default: --quick's sample."""
    quick: bool = False
    """The sample (the default): first episodes of every cell; say --full for all."""
    benchmarks: tuple[str, ...] = BENCHMARKS
    per_cell: int = 0
    """At most this many episodes per cell (a smoke test; 0: the scale's own)."""
    workers: int = 2
    executor: str = "local"
    """Where episodes run: local or ray (evaluation.executors)."""
    address: str = ""
    """Ray cluster address for --executor ray (empty: a private local Ray)."""
    progress: bool = True

    def __post_init__(self):
        if self.full and self.quick:
            raise ValueError("give --quick or --full, not both")
        unknown = sorted(set(self.benchmarks) - set(BENCHMARKS))
        if unknown:
            raise ValueError(f"--benchmarks: {unknown} are not benchmarks; choose from {BENCHMARKS}")
        check_int("--workers", self.workers, low=1)
        check_int("--per-cell", self.per_cell, low=0)
        settings = json.loads(self.settings) if self.settings else {}
        if not isinstance(settings, dict):
            raise ValueError(f"--settings must be a JSON object, got {self.settings!r}")

    @property
    def spec(self) -> ControllerSpec:
        """Your controller's spec (importing its factory and checking its settings)."""
        if not self.controller:
            raise ValueError("--controller is required: package.module:function or a "
                             "registered controller name")
        return ControllerSpec(self.controller, json.loads(self.settings) if self.settings else {},
                              label=USER_ROW)


# -- the stored runs -------------------------------------------------------------------
def stored_rows(benchmark: str) -> list[dict]:
    rows, seen = [], set()
    for run in STORED[benchmark]:
        path = RUNS / run / "episodes.csv"
        if not path.is_file():
            raise ValueError(f"no stored rows at {path}: the suite compares against committed "
                             "runs; restore docs/runs from git")
        with open(path, newline="") as f:
            for r in csv.DictReader(f):
                key = (r["controller"], *(r[k] for k in KEYS[benchmark]))
                if key not in seen:
                    seen.add(key)
                    rows.append(r)
    for r in rows:
        r["success"] = r["success"] == "True"
        for k in ("seed", "episode", "pedestrians", "humans"):
            if k in r:
                r[k] = int(r[k])
    return rows


def sampled_keys(benchmark: str, rows: list[dict], full: bool, per_cell: int = 0) -> list[tuple]:
    """The episodes to run, in stored order: every one (full) or the quick sample; at
    most per_cell of each cell (0: no cap)."""
    keys = list(dict.fromkeys(tuple(r[k] for k in KEYS[benchmark]) for r in rows))
    if not full:
        if benchmark == "crowdnav":
            by_crowd: dict = {}
            for k in keys:
                by_crowd.setdefault(k[0], []).append(k)
            keys = [k for ks in by_crowd.values() for k in ks[:QUICK[benchmark]]]
        else:
            keys = [k for k in keys if k[-1] < QUICK[benchmark]]
    if per_cell:
        n_cell = len(CELL[benchmark])
        seen: dict = {}
        keys = [k for k in keys if seen.setdefault(k[:n_cell], []).append(k) or
                len(seen[k[:n_cell]]) <= per_cell]
    return keys


def twin_scenario() -> ScenarioSpec:
    return ScenarioSpec(**json.loads((RUNS / "hardware_twin" / "summary.json").read_text())["scenario"])


# -- one episode of the user's controller ----------------------------------------------
class AnalyticCall(Exception):
    """The controller called the robots' analytic kinematics."""


def _refuse(*args, **kwargs):
    raise AnalyticCall("the analytic kinematics (robots.kinematics.velocity_to_action)")


def run_suite_job(job: tuple) -> dict:
    """(benchmark, key, spec) -> the episode's row; never raises for the controller's
    errors. The analytic kinematics raise AnalyticCall unless the episode is re-run
    with them, marked analytic."""
    benchmark, key, spec = job
    from sncbf_mj.robots import kinematics
    original = kinematics.velocity_to_action.__code__
    # the function object itself refuses, so that names imported from the module do too;
    # its code runs in the module's globals, which must hold the exception it raises
    kinematics.AnalyticCall = AnalyticCall
    kinematics.velocity_to_action.__code__ = _refuse.__code__
    try:
        try:
            return {**_episode(benchmark, key, spec), "analytic": False, "error": ""}
        except AnalyticCall:
            pass
        finally:
            kinematics.velocity_to_action.__code__ = original
        return {**_episode(benchmark, key, spec), "analytic": True, "error": ""}
    except Exception as exc:  # the controller's fault, recorded with its episode
        return {**dict(zip(KEYS[benchmark], key)), "controller": USER_ROW, "success": False,
                "outcome": "error", "analytic": False, "error": f"{type(exc).__name__}: {exc}"}


def _episode(benchmark: str, key: tuple, spec: ControllerSpec) -> dict:
    if benchmark == "crowdnav":
        from experiments.crowdnav_benchmark import Job, run_job as crowdnav_job
        humans, seed = key
        (row,) = crowdnav_job(Job(humans, spec, (seed,), 0))
        return row
    from sncbf_mj.evaluation.runner import run_job
    if benchmark == "twin":
        scenario, (seed, episode) = twin_scenario(), key
    else:
        robot, n, seed, episode = key
        scenario = ScenarioSpec(robot=robot, pedestrians=n, arena="crossing")
    row = run_job((scenario, spec, seed, episode))
    if benchmark == "density":
        row |= {"robot": key[0], "pedestrians": key[1]}
    return row


# -- the leaderboard -------------------------------------------------------------------
def leaderboard(benchmark: str, mine: list[dict], stored: list[dict]) -> list[dict]:
    """Per cell and row: episodes, failures, collisions, errors, and the exact McNemar
    of your row against it on the same episodes."""
    ids = {tuple(r[k] for k in KEYS[benchmark]) for r in mine}
    stored = [r for r in stored if tuple(r[k] for k in KEYS[benchmark]) in ids]
    analytic = any(r.get("analytic") for r in mine)
    out = []
    cells = dict.fromkeys(tuple(r[k] for k in CELL[benchmark]) for r in mine)
    for cell in cells:
        in_cell = lambda r: tuple(r[k] for k in CELL[benchmark]) == cell
        mine_c = {tuple(r[k] for k in KEYS[benchmark]): r for r in mine if in_cell(r)}
        rows = {USER_ROW + (ANALYTIC if analytic else ""): mine_c}
        for r in stored:
            if in_cell(r):
                rows.setdefault(r["controller"], {})[tuple(r[k] for k in KEYS[benchmark])] = r
        for name, eps in rows.items():
            shared = [k for k in mine_c if k in eps]
            b = sum(not mine_c[k]["success"] and eps[k]["success"] for k in shared)
            c = sum(mine_c[k]["success"] and not eps[k]["success"] for k in shared)
            out.append({"benchmark": benchmark, **dict(zip(CELL[benchmark], cell)), "row": name,
                        "episodes": len(eps),
                        "failures": sum(not r["success"] for r in eps.values()),
                        "failure_rate": sum(not r["success"] for r in eps.values()) / len(eps),
                        "collisions": sum(r["outcome"] == "collision" for r in eps.values()),
                        "errors": sum(r["outcome"] == "error" for r in eps.values()),
                        "only_yours_fail": b, "only_this_fails": c,
                        "exact_mcnemar_p": exact_mcnemar(b, c) if not name.startswith(USER_ROW) else None})
    return out


def markdown(board: list[dict], skipped: dict, errors: list[dict]) -> str:
    lines = []
    for bench in dict.fromkeys(r["benchmark"] for r in board):
        lines += [f"## {bench}", "", "| cell | row | episodes | failure rate | collisions | "
                  "errors | only yours fail / only it fails | exact McNemar p |",
                  "|---|---|---|---|---|---|---|---|"]
        for r in (r for r in board if r["benchmark"] == bench):
            cell = " ".join(f"{k}={r[k]}" for k in CELL[bench]) or "-"
            p = "-" if r["exact_mcnemar_p"] is None else f"{r['exact_mcnemar_p']:.3g}"
            lines.append(f"| {cell} | {r['row']} | {r['episodes']} | {r['failure_rate']:.2f} | "
                         f"{r['collisions']} | {r['errors']} | {r['only_yours_fail']} / "
                         f"{r['only_this_fails']} | {p} |")
        lines.append("")
    for bench, why in skipped.items():
        lines += [f"## {bench}", "", why, ""]
    if errors:
        lines += ["## Errors", ""] + [f"- {e['benchmark']} {e['key']}: {e['error']}" for e in errors[:20]]
    return "\n".join(lines) + "\n"


def main(a: Args) -> dict:
    t0 = time.perf_counter()
    spec = a.spec
    benches = [b for b in a.benchmarks if b not in NOT_DRIVEN]
    skipped = {b: NOT_DRIVEN[b] for b in a.benchmarks if b in NOT_DRIVEN}
    stored = {b: stored_rows(b) for b in benches}
    jobs = [(b, key, spec) for b in benches
            for key in sampled_keys(b, stored[b], a.full, a.per_cell)]
    print(f"{len(jobs)} episodes of {a.controller} ({'full' if a.full else 'quick'}): "
          + ", ".join(f"{b} {sum(j[0] == b for j in jobs)}" for b in benches))
    rows: list[dict | None] = [None] * len(jobs)
    for i, row in get_executor(a.executor)(run_suite_job, jobs, a.workers, a.address):
        rows[i] = {"benchmark": jobs[i][0], **row}
        if a.progress:
            print(f"\r{sum(r is not None for r in rows)}/{len(jobs)} episodes, "
                  f"{time.perf_counter() - t0:.0f} s", end="", flush=True)
    print()
    board = [r for b in benches for r in leaderboard(b, [x for x in rows if x["benchmark"] == b],
                                                      stored[b])]
    errors = [{"benchmark": r["benchmark"], "key": {k: r[k] for k in KEYS[r["benchmark"]]},
               "error": r["error"]} for r in rows if r.get("error")]
    text = markdown(board, skipped, errors)
    name = a.name or a.controller.split(":")[0].split(".")[-1]  # examples.cv_mpc:make -> cv_mpc
    result = {"controller": a.controller, "settings": a.spec.settings, "scale": "full" if a.full else "quick",
              "leaderboard": board, "not_driven": skipped, "errors": errors,
              "analytic": any(r.get("analytic") for r in rows), "git": git_hash(),
              "wall_s": time.perf_counter() - t0}
    result["provenance"] = provenance("experiments.suite", a, result)
    with StagedRun(RESULTS_DIR / "suite" / name, "--name") as stage:
        write_csv_atomic(stage.dir / "episodes.csv", [_flat(r) for r in rows])
        write_json_atomic(stage.dir / "leaderboard.json", result)
        write_atomic(stage.dir / "leaderboard.md", text.encode())
        plot(stage.dir / "leaderboard.png", board)
    print(text)
    print(f"wrote {RESULTS_DIR / 'suite' / name}/ in {time.perf_counter() - t0:.0f} s")
    return result


def _flat(row: dict) -> dict:
    """Episode rows of the three benchmarks share one CSV: every row gets every column."""
    cols = ("benchmark", "robot", "pedestrians", "humans", "seed", "episode", "controller",
            "outcome", "success", "time", "steps", "analytic", "error")
    return {c: row.get(c, "") for c in cols}


def plot(path, board: list[dict]) -> None:
    """Failure rate of every row in every cell, your row first."""
    from sncbf_mj.render.plots import plot_leaderboard
    plot_leaderboard(path, board, CELL, USER_ROW)


if __name__ == "__main__":
    run_command(main, parse_dataclass(Args, None, __doc__))
