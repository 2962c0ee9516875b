"""Highway episodes and the paper's table: one row per episode, collision rates in %
with mean (std) over evaluation seeds.

A policy is a callable (env, obs) -> meta-action index. Episode e of evaluation seed s
draws its traffic from np.random.SeedSequence([s, e]): every controller meets the same
episodes.
"""
from __future__ import annotations

from typing import Callable

import numpy as np

from sncbf_mj.evaluation.stats import paired_failures
from sncbf_mj.scenarios.highway import HighwayEnv
from sncbf_mj.scenarios.meta_actions import BRAKE, IDLE, LANE_LEFT, LANE_RIGHT

Policy = Callable[[HighwayEnv, object], int]


def episode_rng(seed: int, episode: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, episode]))


def highway_episode(env: HighwayEnv, policy: Policy, seed: int, episode: int) -> dict:
    """Run one episode to its end; a row of outcomes."""
    obs = env.reset(rng=episode_rng(seed, episode))
    x0 = float(obs.ego[0])
    within, speeds, lane_changes, brakes, decisions = [], [], 0, 0, 0
    while True:
        within.append(env.vehicles_within(50.0))
        a = int(policy(env, obs))
        lane_changes += a in (LANE_LEFT, LANE_RIGHT)
        brakes += a == BRAKE
        obs, info = env.step(a)
        decisions += 1
        speeds.append(info.speed)
        if info.done:
            break
    return {"seed": seed, "episode": episode, "vehicles": env.config.vehicles,
            "collision": int(info.collision), "off_road": int(info.off_road),
            "flipped": int(not info.upright), "failure": int(info.failure),
            "time": info.time, "decisions": decisions,
            "distance": float(obs.ego[0]) - x0, "mean_speed": float(np.mean(speeds)),
            "lane_changes": lane_changes, "brakes": brakes,
            "vehicles_within_50m": float(np.mean(within))}


def idle_policy(env, obs) -> int:
    return IDLE


def table(rows: list[dict], controllers: list[str], counts: list[int]) -> dict:
    """{controller: {count: {mean, std, per_seed, episodes, failures}}}, collision
    rates in % per evaluation seed (std over seeds, ddof 0 as over the paper's 5 seeds)."""
    out: dict = {}
    for c in controllers:
        out[c] = {}
        for n in counts:
            sel = [r for r in rows if r["controller"] == c and r["vehicles"] == n]
            if not sel:
                continue
            seeds = sorted({r["seed"] for r in sel})
            per = [100.0 * np.mean([r["collision"] for r in sel if r["seed"] == s]) for s in seeds]
            out[c][n] = {"mean": float(np.mean(per)), "std": float(np.std(per)), "per_seed": per,
                         "episodes": len(sel), "collisions": int(sum(r["collision"] for r in sel)),
                         "failures": int(sum(r["failure"] for r in sel)),
                         "mean_speed": float(np.mean([r["mean_speed"] for r in sel])),
                         "vehicles_within_50m": float(np.mean([r["vehicles_within_50m"] for r in sel]))}
    return out


def paired(rows: list[dict], first: str, second: str, counts: list[int]) -> dict:
    """Exact McNemar test on collisions per vehicle count (evaluation.stats)."""
    out = {}
    for n in counts:
        sel = [dict(r, success=not r["collision"]) for r in rows if r["vehicles"] == n]
        if any(r["controller"] == first for r in sel) and any(r["controller"] == second for r in sel):
            out[n] = paired_failures(sel, first, second)
    return out
