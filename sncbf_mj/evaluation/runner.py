"""Evaluate controllers on the same randomised episodes.

Episode e of seed s resets the world with seed `s * 100_000 + e`, so every controller
meets the same starts, goals and crowds. Results are per-episode rows plus, per
controller, the mean and standard deviation over seeds of each seed's summary.
"""
from __future__ import annotations

import dataclasses
from typing import Sequence

import numpy as np
import torch
from tqdm import tqdm

from sncbf_mj.evaluation.executors import get_executor
from sncbf_mj.evaluation.episodes import EpisodeResult, run_episode, summarise
from sncbf_mj.evaluation.specs import ControllerSpec, EvalProtocol, ScenarioSpec

Job = tuple[ScenarioSpec, ControllerSpec, int, int]
"""(scenario, controller, seed, episode)."""


def episode_seed(seed: int, episode: int) -> int:
    return seed * 100_000 + episode


def run_job(job: Job) -> dict:
    """One episode of one controller: its row."""
    import sncbf_mj  # noqa: F401  (GL backend before mujoco, in a fresh worker)
    torch.set_num_threads(1)
    scenario, controller, seed, episode = job
    env = scenario.make(controller.history_len(scenario.robot))
    s = episode_seed(seed, episode)
    r = run_episode(env, controller.build(env, s), s)
    # the group's seed and episode index, beside the episode's own reset seed
    return {**r.row(), "controller": controller.row_name, "seed": seed, "episode": episode,
            "reset_seed": s}


def run_jobs(jobs: list[Job], protocol: EvalProtocol, progress: bool) -> list[dict]:
    """Every job on the protocol's executor (evaluation.executors); rows in job order."""
    execute = get_executor(protocol.executor)
    rows: list[dict | None] = [None] * len(jobs)
    with tqdm(total=len(jobs), desc="evaluate", disable=not progress) as bar:
        for i, row in execute(run_job, jobs, protocol.workers, protocol.address):
            rows[i] = row
            bar.update()
    return rows


def evaluate(scenario: ScenarioSpec, controllers: Sequence[ControllerSpec],
             protocol: EvalProtocol, progress: bool = True) -> list[dict]:
    """Per-episode rows for every controller, seed and episode (in that order)."""
    names = [c.row_name for c in controllers]
    if len(set(names)) != len(names):
        raise ValueError(f"controller row names must be unique, got {names}; set label=")
    get_executor(protocol.executor)
    jobs = [(scenario, c, s, e) for c in controllers for s in protocol.seeds
            for e in range(protocol.episodes_per_seed)]
    return run_jobs(jobs, protocol, progress)


def _mean_std(values: list[float]) -> dict:
    """Mean and std over the finite values (nan when none: e.g. no seed reached a goal)."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not len(v):
        return {"mean": float("nan"), "std": float("nan")}
    return {"mean": float(v.mean()), "std": float(v.std())}


def summarise_rows(rows: list[dict]) -> dict:
    """Per controller (in order of first appearance): mean and std over seeds of each
    per-seed summary figure, plus the number of seeds and episodes."""
    if not rows:
        raise ValueError("summarise_rows needs at least one row")
    fields = {f.name for f in dataclasses.fields(EpisodeResult)}
    out = {}
    for c in dict.fromkeys(r["controller"] for r in rows):
        per_seed = []
        for s in sorted({r["seed"] for r in rows if r["controller"] == c}):
            res = [EpisodeResult(**{k: v for k, v in r.items() if k in fields})
                   for r in rows if r["controller"] == c and r["seed"] == s]
            per_seed.append(summarise(res))
        keys = per_seed[0].keys()
        out[c] = {k: _mean_std([p[k] for p in per_seed]) for k in keys}
        out[c]["seeds"] = len(per_seed)
        out[c]["episodes"] = sum(p["episodes"] for p in per_seed)
    return out
