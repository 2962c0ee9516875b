"""Resumable sweeps: a grid of (scenario, controller, seed, episodes) jobs.

    jobs = [SweepJob(ScenarioSpec("car", 60, arena="crossing"), ControllerSpec("spfm"), 0, 50)]
    rows = run_sweep(jobs, JobStore(run_dir / "jobs"), executor="ray")

`run_sweep_job` is the one pure job function: its rows depend only on the job (episode
e of seed s resets with `episode_seed(s, e)`, as in `evaluate`, so every controller
meets the same episodes, on any executor). Each finished job is written at once to
`<store>/<key>.json` (atomically), where the key is a sha256 over the job's settings
and the bytes of every checkpoint it names: a sweep killed halfway and run again
skips the jobs it has and loses nothing, while a changed setting or checkpoint gets a
fresh key.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import torch
from tqdm import tqdm

from sncbf_mj.common.io import write_json_atomic
from sncbf_mj.common.settings import non_default
from sncbf_mj.evaluation.episodes import run_episode
from sncbf_mj.evaluation.executors import get_executor
from sncbf_mj.evaluation.runner import episode_seed
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
from sncbf_mj.scenarios.sensing import fitted_sensing_radius

FORMAT = 1
"""Version of the per-job file; a change invalidates every stored job."""
CHECKPOINT_SUFFIXES = (".pt", ".zip")
"""Settings naming files with these suffixes are checkpoints: their bytes enter the key."""


@dataclass(frozen=True)
class SweepJob:
    scenario: ScenarioSpec
    controller: ControllerSpec
    seed: int
    episodes: int
    """Episodes 0 .. episodes-1 of `seed`."""

    def describe(self) -> dict:
        """The job's settings as JSON-ready values (the scenario's non-default fields, so
        that a field added with a default keeps every key)."""
        return {"scenario": {"type": "ScenarioSpec", **non_default(self.scenario)},
                "controller": {"name": self.controller.name,
                               "settings": {k: setting_value(v)
                                            for k, v in self.controller.settings.items()},
                               "label": self.controller.row_name},
                "seed": self.seed, "episodes": self.episodes}

    def key(self) -> str:
        """sha256 (hex, 16 characters) of the settings and the named checkpoints' bytes."""
        h = hashlib.sha256(json.dumps([FORMAT, self.describe()], sort_keys=True).encode())
        for value in self.controller.settings.values():
            for part in str(value).split(","):
                p = Path(part)
                if part and p.suffix in CHECKPOINT_SUFFIXES and p.is_file():
                    h.update(hashlib.sha256(p.read_bytes()).digest())
        return h.hexdigest()[:16]


def setting_value(value):
    """A controller setting as a JSON value for the job key: a config dataclass as its
    type and non-default fields (so a field added later with a default keeps every key),
    anything else as its string."""
    if dataclasses.is_dataclass(value):
        return {"type": type(value).__name__, **non_default(value)}
    return str(value)


def rows_digest(rows: list[dict]) -> str:
    """sha256 (hex) of rows as canonical JSON."""
    return hashlib.sha256(json.dumps(rows, sort_keys=True).encode()).hexdigest()


def run_sweep_job(job: SweepJob) -> tuple[list[dict], float]:
    """The job's episodes, one row each (pure: the same job gives the same rows), and
    the wall time [s] it took (kept beside the rows, for cost estimates)."""
    import sncbf_mj  # noqa: F401  (GL backend before mujoco, in a fresh worker)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    sc = job.scenario
    env = sc.make(job.controller.history_len(sc.robot))
    radius = fitted_sensing_radius(sc.robot)
    rows = []
    for e in range(job.episodes):
        s = episode_seed(job.seed, e)
        r = run_episode(env, job.controller.build(env, s), s, sensing_radius=radius)
        rows.append({**r.row(), "robot": sc.robot, "pedestrians": sc.pedestrians,
                     "arena": sc.arena, "controller": job.controller.row_name,
                     "seed": job.seed, "episode": e, "reset_seed": s})
    return rows, time.perf_counter() - t0


class JobStore:
    """Per-job result files in one folder.

    Each file holds its job's key, settings and rows, and a sha256 of the rows. A file
    is trusted only when all of these match the job asked for: anything else (a
    truncated or edited file, another job's file under this name, a file of an older
    format) is reported on stderr and the job runs again, so a stored job is never
    half-trusted."""

    def __init__(self, folder: str | Path):
        self.folder = Path(folder)

    def path(self, job: SweepJob) -> Path:
        return self.folder / f"{job.key()}.json"

    def load(self, job: SweepJob) -> list[dict] | None:
        """The stored rows of `job`, or None when it has no trusted file."""
        p = self.path(job)
        if not p.is_file():
            return None
        problem = self._check(p, job)
        if problem:
            print(f"[sweep] ignoring {p}: {problem}; the job runs again", file=sys.stderr)
            return None
        return json.loads(p.read_text())["rows"]

    @staticmethod
    def _check(p: Path, job: SweepJob) -> str:
        """Why the file at `p` is not `job`'s result ('' when it is)."""
        try:
            d = json.loads(p.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            return f"unreadable ({exc})"
        if not isinstance(d, dict) or d.get("format") != FORMAT:
            return f"not a job file of format {FORMAT}"
        if d.get("key") != job.key():
            return f"its key {d.get('key')!r} is not the job's {job.key()!r}"
        if json.dumps(d.get("job"), sort_keys=True) != json.dumps(job.describe(), sort_keys=True):
            return "its settings are not the job's"
        if not isinstance(d.get("rows"), list) or d.get("rows_sha256") != rows_digest(d["rows"]):
            return "its rows do not match their stored sha256"
        return ""

    def save(self, job: SweepJob, rows: list[dict], wall_s: float) -> None:
        write_json_atomic(self.path(job), {"format": FORMAT, "key": job.key(),
                                           "job": job.describe(), "wall_s": wall_s,
                                           "rows_sha256": rows_digest(rows), "rows": rows})

    def seconds_per_episode(self) -> dict[tuple[str, int, str], float]:
        """Measured cost of every stored job: {(robot, pedestrians, row): s per episode}."""
        out: dict[tuple[str, int, str], list[float]] = {}
        for p in self.folder.glob("*.json"):
            try:
                d = json.loads(p.read_text())
                j = d["job"]
            except (OSError, UnicodeDecodeError, json.JSONDecodeError, KeyError, TypeError):
                continue  # not a usable job file: load() reports it when its job comes up
            sc = {**dataclasses.asdict(ScenarioSpec()), **j["scenario"]}  # the stored non-defaults
            key = (sc["robot"], sc["pedestrians"], j["controller"]["label"])
            out.setdefault(key, []).append(d.get("wall_s", float("nan")) / max(1, j["episodes"]))
        return {k: float(sum(v) / len(v)) for k, v in out.items()}


def run_sweep(jobs: Sequence[SweepJob], store: JobStore, executor: str = "local",
              workers: int = 2, address: str = "", progress: bool = True) -> list[dict]:
    """Rows of every job, in job order; jobs already in `store` are not run again."""
    keys = [j.key() for j in jobs]
    if len(set(keys)) != len(keys):
        raise ValueError("run_sweep: two jobs are the same job; remove the duplicate")
    execute = get_executor(executor)
    results: list[list[dict] | None] = [store.load(j) for j in jobs]
    todo = [i for i, r in enumerate(results) if r is None]
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="sweep", disable=not progress)
    with bar:
        for k, (rows, wall_s) in execute(run_sweep_job, [jobs[i] for i in todo], workers, address):
            store.save(jobs[todo[k]], rows, wall_s)
            results[todo[k]] = rows
            bar.update()
    return [row for rows in results for row in rows]
