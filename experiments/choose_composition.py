"""Choose the deployed composition once, on the choice seeds of all three crowd benchmarks.

    python -m experiments.choose_composition \\
        --candidates '{"deployed": {}, "routed": {"planner": {"route": {"resolution": 0.15}}}}'

Each candidate is a set of JSON overrides of controllers.compositions.DEPLOYED. Every
candidate's SN-CBF row (the filter over its planner) runs on the same choice episodes,
never on the headline seeds 10-14:
  - the hardware twin: seeds 0 .. --twin-seeds - 1, --twin-episodes each;
  - CrowdNav's validation cases (seeds 0-99), --crowdnav-cases of them, at 5 and 20 humans;
  - the density study at 60 pedestrians, every robot, seeds 0 .. 4, --density-episodes each
    (its resumable job store: a killed run carries on).
It prints one table (failures per benchmark, CrowdNav success and time to goal) and the
exact McNemar test of every candidate against the first on the same episodes, and writes
results/choose_composition/<name>/ (summary.json, table.txt) in one piece; each
benchmark's own run folder is kept beside it.
"""
from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass
from pathlib import Path

import sncbf_mj  # noqa: F401
from experiments import crowdnav_benchmark, density_study, hardware_twin
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_json_atomic
from sncbf_mj.common.paths import RESULTS_DIR
from sncbf_mj.common.provenance import provenance
from sncbf_mj.common.validation import check_int
from sncbf_mj.controllers.compositions import deployed_with, non_default
from sncbf_mj.evaluation.stats import paired_failures


@dataclass(frozen=True)
class Args:
    candidates: str = '{"deployed": {}}'
    """JSON {name: overrides of the deployed composition}; the first is the reference."""
    twin_seeds: int = 5
    twin_episodes: int = 20
    crowdnav_cases: int = 100
    density_episodes: int = 10
    benchmarks: tuple[str, ...] = ("twin", "crowdnav", "density")
    workers: int = 2
    name: str = "default"
    root: str = ""
    """Folder of the run folders (default: results/choose_composition)."""
    progress: bool = False

    def __post_init__(self):
        for n in ("twin_seeds", "twin_episodes", "crowdnav_cases", "density_episodes", "workers"):
            check_int(f"--{n.replace('_', '-')}", getattr(self, n), low=1)
        bad = set(self.benchmarks) - {"twin", "crowdnav", "density"}
        if bad:
            raise ValueError(f"--benchmarks: {sorted(bad)} unknown; choose from twin crowdnav density")
        self.parsed()

    def parsed(self) -> dict[str, str]:
        """{candidate: its overrides as JSON}, each checked."""
        try:
            cands = json.loads(self.candidates)
        except json.JSONDecodeError as exc:
            raise ValueError(f"--candidates is not JSON ({exc})") from None
        if not isinstance(cands, dict) or not cands:
            raise ValueError("--candidates must be a JSON object {name: overrides}")
        out = {k: json.dumps(v) for k, v in cands.items()}
        for k, v in out.items():
            deployed_with(v, f"--candidates[{k!r}]")
        return out


def failures(rows: list[dict], key: str = "success") -> int:
    return sum(not r[key] for r in rows)


def twin_rows(a: Args, name: str, overrides: str, root: Path) -> list[dict]:
    hardware_twin.main(hardware_twin.Args(
        seed=0, seeds=a.twin_seeds, episodes=a.twin_episodes, overrides=overrides,
        ablations=False, floor=False, video=False, workers=a.workers, progress=a.progress,
        out=str(root / "twin" / name)))
    return [r for r in _csv(root / "twin" / name / "episodes.csv") if r["controller"] == "sncbf"]


def crowdnav_rows(a: Args, name: str, overrides: str, root: Path) -> list[dict]:
    crowdnav_benchmark.main(crowdnav_benchmark.Args(
        humans=(5, 20), controllers=("sncbf",), split="val", cases=a.crowdnav_cases,
        overrides=overrides, workers=a.workers, progress=a.progress, root=str(root / "crowdnav"),
        name=name))
    return [{**row, "episode": row["seed"], "seed": row["humans"]}
            for row in _csv(root / "crowdnav" / name / "episodes.csv")]


def density_rows(a: Args, name: str, overrides: str, root: Path) -> list[dict]:
    density_study.main(density_study.Args(
        densities=(60,), controllers=("sncbf",), seed=0, seeds=5, episodes=a.density_episodes,
        overrides=overrides, workers=a.workers, progress=a.progress,
        root=str(root / "density"), name=name))
    return [{**row, "seed": f"{row['robot']}/{row['seed']}"}
            for row in _csv(root / "density" / name / "episodes.csv")]


def _csv(path: Path) -> list[dict]:
    import csv
    with open(path) as f:
        rows = list(csv.DictReader(f))
    for row in rows:
        row["success"] = row["success"] == "True"
    return rows


RUNNERS = {"twin": twin_rows, "crowdnav": crowdnav_rows, "density": density_rows}


def benchmark_checkpoints(root: Path, results: dict) -> list[str]:
    """Every checkpoint the benchmarks' own run folders recorded in their provenance."""
    found = set()
    for bench, by_name in results.items():
        for name in by_name:
            path = root / bench / name / "summary.json"
            if path.is_file():
                found |= set(json.loads(path.read_text()).get("provenance", {}).get("checkpoints", {}))
    return sorted(found)


def main(a: Args) -> dict:
    t0 = time.perf_counter()
    root = Path(a.root) if a.root else RESULTS_DIR / "choose_composition"
    cands = a.parsed()
    results: dict = {}
    for bench in a.benchmarks:
        for name, overrides in cands.items():
            rows = RUNNERS[bench](a, name, overrides, root)
            results.setdefault(bench, {})[name] = [{**r, "controller": name} for r in rows]
    first = next(iter(cands))
    lines, summary = [], {}
    for bench, by_name in results.items():
        lines.append(f"\n{bench}:")
        for name, rows in by_name.items():
            s = {"episodes": len(rows), "failures": failures(rows)}
            if bench == "crowdnav":
                for n in (5, 20):
                    sub = [r for r in rows if int(r["humans"]) == n]
                    ttg = [float(r["time"]) for r in sub if r["success"]]
                    s[f"success_{n}"] = sum(r["success"] for r in sub) / max(1, len(sub))
                    s[f"time_to_goal_{n}_s"] = sum(ttg) / max(1, len(ttg))
            if bench == "density":
                for robot in dict.fromkeys(r["robot"] for r in rows):
                    s[f"failures_{robot}"] = failures([r for r in rows if r["robot"] == robot])
            if name != first:
                s["vs_first"] = paired_failures(by_name[first] + rows, name, first)
            summary.setdefault(bench, {})[name] = s
            extra = ", ".join(f"{k} {v:.3f}" if isinstance(v, float) else f"{k} {v}"
                              for k, v in s.items() if k not in ("episodes", "failures", "vs_first"))
            test = (f"; vs {first}: {s['vs_first']['only_first_fails']} vs "
                    f"{s['vs_first']['only_second_fails']} discordant, exact McNemar p = "
                    f"{s['vs_first']['exact_mcnemar_p']:.2g}" if "vs_first" in s else "")
            lines.append(f"  {name:<16} failures {s['failures']:4d} of {s['episodes']:4d}"
                         + (f" ({extra})" if extra else "") + test)
    text = "\n".join(lines)
    run = root / a.name
    with StagedRun(run, "--name") as stage:
        result = {
            "experiment": "choose_composition", "summary": summary, "args": dataclasses.asdict(a),
            "candidates": {k: non_default(deployed_with(v)) for k, v in cands.items()},
            "git": git_hash(), "wall_s": time.perf_counter() - t0}
        result["checkpoints_read"] = benchmark_checkpoints(root, results)
        result["provenance"] = provenance("experiments.choose_composition", a, result)
        write_json_atomic(stage.dir / "summary.json", result)
        write_atomic(stage.dir / "table.txt", (text + "\n").encode())
    print(f"{text}\nwrote {run}/ in {time.perf_counter() - t0:.0f} s")
    return summary


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())
