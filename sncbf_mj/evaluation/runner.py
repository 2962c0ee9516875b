"""Evaluate controllers on the same randomised episodes, in a local process pool.

Episode e of seed s resets the world with seed `s * 100_000 + e`, so every controller
meets the same starts, goals and crowds. Results are per-episode rows plus, per
controller, the mean and standard deviation over seeds of each seed's summary.
"""
from __future__ import annotations

import dataclasses
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context

import numpy as np
import torch
from tqdm import tqdm

CONTROLLERS = ("sncbf", "nominal", "spfm")


@dataclass(frozen=True)
class EvalSpec:
    robot: str = "car"
    pedestrians: int = 6
    arena_half_size: float = 4.0
    time_limit: float = 20.0
    min_goal_distance: float = 4.0
    seeds: tuple[int, ...] = (0, 1, 2, 3, 4)
    episodes_per_seed: int = 4
    dynamics: str = ""
    """Dynamics checkpoint path."""
    barrier: str = ""
    """SN-CBF checkpoint path, or comma-separated paths: an ensemble (mean B)."""
    candidates: int = 128
    sensing_radius: float = 3.0
    b_clip: float = 0.1
    pedestrians_see_robot: bool = False
    """Whether ORCA pedestrians avoid the robot."""
    workers: int = 2


def episode_seed(seed: int, episode: int) -> int:
    return seed * 100_000 + episode


def make_nav_config(spec: EvalSpec, history_len: int = 8):
    from sncbf_mj.crowd.orca import CrowdConfig
    from sncbf_mj.envs.navigation import NavConfig
    from sncbf_mj.robots import make_robot
    crowd = CrowdConfig(sees_robot=spec.pedestrians_see_robot,
                        robot_radius=make_robot(spec.robot).radius)
    return NavConfig(robot=spec.robot, n_pedestrians=spec.pedestrians,
                     arena_half_size=spec.arena_half_size, time_limit=spec.time_limit,
                     min_goal_distance=spec.min_goal_distance, history_len=history_len,
                     crowd=crowd)


def build_controller(name: str, spec: EvalSpec, env, seed: int):
    """A fresh controller; its sampling generator is seeded from the episode seed."""
    from sncbf_mj.controllers.goal_seeking import GoalSeekingController
    from sncbf_mj.controllers.sampling_pfm import SamplingPFMController, SPFMConfig
    from sncbf_mj.controllers.sncbf_controller import SNCBFController, SNCBFControllerConfig
    from sncbf_mj.dynamics.checkpoint import load_dynamics
    from sncbf_mj.evaluation.episodes import NominalController
    from sncbf_mj.sncbf.ensemble import load_barrier
    gen = torch.Generator().manual_seed(seed)
    if name == "nominal":
        return NominalController(GoalSeekingController(env.robot))
    dynamics, _ = load_dynamics(spec.dynamics, robot=spec.robot)
    if name == "spfm":
        return SamplingPFMController(env.robot, dynamics, SPFMConfig(candidates=spec.candidates), gen)
    if name == "sncbf":
        barrier = load_barrier(spec.barrier, robot=spec.robot, history_len=env.config.history_len)
        cfg = SNCBFControllerConfig(spec.candidates, spec.sensing_radius, spec.b_clip)
        return SNCBFController(env.robot, dynamics, barrier, cfg, gen)
    raise ValueError(f"unknown controller {name!r}; choose one of {CONTROLLERS}")


def _run_chunk(job: tuple[str, EvalSpec, int, list[int]]) -> list[dict]:
    """Worker: one controller, one seed, several episodes."""
    import sncbf_mj  # noqa: F401  (GL backend before mujoco)
    from sncbf_mj.envs.navigation import NavigationEnv
    from sncbf_mj.evaluation.episodes import run_episode
    torch.set_num_threads(1)
    name, spec, seed, episodes = job
    env = NavigationEnv(make_nav_config(spec))
    rows = []
    for e in episodes:
        s = episode_seed(seed, e)
        ctrl = build_controller(name, spec, env, s)
        r = run_episode(env, ctrl, s)
        # the group's seed and episode index, beside the episode's own reset seed
        rows.append({**r.row(), "controller": name, "seed": seed, "episode": e, "reset_seed": s})
    return rows


def evaluate(spec: EvalSpec, controllers=CONTROLLERS, progress: bool = True) -> list[dict]:
    """Per-episode rows for every controller, seed and episode."""
    jobs = [(c, spec, s, [e]) for c in controllers for s in spec.seeds
            for e in range(spec.episodes_per_seed)]
    rows: list[dict] = []
    bar = tqdm(total=len(jobs), desc="evaluate", disable=not progress)
    if spec.workers <= 1:
        for j in jobs:
            rows += _run_chunk(j)
            bar.update()
    else:
        with ProcessPoolExecutor(spec.workers, mp_context=get_context("spawn")) as pool:
            for out in pool.map(_run_chunk, jobs):
                rows += out
                bar.update()
    bar.close()
    return rows


def summarise_rows(rows: list[dict]) -> dict:
    """Per controller: mean and std over seeds of each per-seed summary figure."""
    from sncbf_mj.evaluation.episodes import EpisodeResult, summarise
    fields = {f.name for f in dataclasses.fields(EpisodeResult)}
    out = {}
    for c in sorted({r["controller"] for r in rows}, key=CONTROLLERS.index):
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
