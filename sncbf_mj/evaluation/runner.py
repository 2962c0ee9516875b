"""Evaluate controllers on the same randomised episodes.

Episode e of seed s resets the world with seed `s * 100_000 + e`, so every controller
meets the same starts, goals and crowds. Results are per-episode rows plus, per
controller, the mean and standard deviation over seeds of each seed's summary.
"""
from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from typing import Callable, Sequence

import numpy as np
import torch
from tqdm import tqdm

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


def run_local(jobs: list[Job], protocol: EvalProtocol, progress: bool) -> list[dict]:
    """In this process (workers 1) or a spawn-context process pool; rows in job order."""
    rows: list[dict] = []
    bar = tqdm(total=len(jobs), desc="evaluate", disable=not progress)
    if protocol.workers <= 1:
        for j in jobs:
            rows.append(run_job(j))
            bar.update()
    else:
        with ProcessPoolExecutor(protocol.workers, mp_context=get_context("spawn")) as pool:
            for row in pool.map(run_job, jobs):
                rows.append(row)
                bar.update()
    bar.close()
    return rows


EXECUTORS: dict[str, Callable[[list[Job], EvalProtocol, bool], list[dict]]] = {"local": run_local}


def evaluate(scenario: ScenarioSpec, controllers: Sequence[ControllerSpec],
             protocol: EvalProtocol, progress: bool = True) -> list[dict]:
    """Per-episode rows for every controller, seed and episode (in that order)."""
    names = [c.row_name for c in controllers]
    if len(set(names)) != len(names):
        raise ValueError(f"controller row names must be unique, got {names}; set label=")
    if protocol.executor not in EXECUTORS:
        raise ValueError(f"unknown executor {protocol.executor!r}; choose one of {sorted(EXECUTORS)}")
    jobs = [(scenario, c, s, e) for c in controllers for s in protocol.seeds
            for e in range(protocol.episodes_per_seed)]
    return EXECUTORS[protocol.executor](jobs, protocol, progress)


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
        out[c] = {k: {"mean": float(np.nanmean([p[k] for p in per_seed])),
                      "std": float(np.nanstd([p[k] for p in per_seed]))} for k in keys}
        out[c]["seeds"] = len(per_seed)
        out[c]["episodes"] = sum(p["episodes"] for p in per_seed)
    return out
