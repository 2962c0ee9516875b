"""Highway episodes and the paper's table: one row per episode, collision rates in %
with mean (std) over evaluation seeds.

A controller is any meta-action controller (controllers.base protocol, registered with
actions="meta"); episodes run through evaluation.episodes.run_episode, the crowd's loop.
Episode e of evaluation seed s draws its traffic from np.random.SeedSequence([s, e]):
every controller meets the same episodes.
"""
from __future__ import annotations

import numpy as np

from sncbf_mj.controllers.base import Controller, Decision
from sncbf_mj.evaluation.episodes import EpisodeResult, forward_invariance, run_episode
from sncbf_mj.evaluation.stats import paired_failures
from sncbf_mj.scenarios.highway import HighwayEnv
from sncbf_mj.scenarios.meta_actions import BRAKE, LANE_LEFT, LANE_RIGHT

NEAR_DISTANCE = 50.0
"""[m] the row's traffic density: vehicles within this distance along the road."""


def episode_rng(seed: int, episode: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([seed, episode]))


class _Counting:
    """A controller seen through: the traffic near the ego at each decision, and the
    lane changes and brakes it chose."""

    def __init__(self, controller: Controller):
        self.controller = controller
        self.within, self.lane_changes, self.brakes, self.x0 = [], 0, 0, None

    def reset(self, state: np.ndarray) -> None:
        self.x0 = float(state[0])
        self.controller.reset(state)

    def decide(self, obs) -> Decision:
        gap = np.abs(obs.obstacles_world[:, -1, 0] - obs.ego[0])
        self.within.append(int(np.sum(gap <= NEAR_DISTANCE)))
        decision = self.controller.decide(obs)
        self.lane_changes += decision.action in (LANE_LEFT, LANE_RIGHT)
        self.brakes += decision.action == BRAKE
        return decision


def highway_episode(env: HighwayEnv, controller: Controller, seed: int, episode: int) -> dict:
    """Run one episode to its end; a row of outcomes."""
    seen, last = _Counting(controller), {}

    def record(env, obs, info, decision):
        last.setdefault("speeds", []).append(info.speed)
        last.update(obs=obs, info=info)

    result = run_episode(env, seen, seed, on_step=record, rng=episode_rng(seed, episode))
    info, obs = last["info"], last["obs"]
    return {"seed": seed, "episode": episode, "vehicles": env.config.vehicles,
            "collision": int(info.collision), "off_road": int(info.off_road),
            "flipped": int(not info.upright), "failure": int(info.failure),
            "time": info.time, "decisions": result.steps,
            "distance": float(obs.ego[0]) - seen.x0, "mean_speed": float(np.mean(last["speeds"])),
            "lane_changes": seen.lane_changes, "brakes": seen.brakes,
            "vehicles_within_50m": float(np.mean(seen.within)),
            "min_separation": result.min_separation,
            "barrier_decisions": result.barrier_decisions,
            "positive_states": result.positive_states, "kept_positive": result.kept_positive,
            "empty_feasible": result.empty_feasible}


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
                         "vehicles_within_50m": float(np.mean([r["vehicles_within_50m"] for r in sel])),
                         **forward_invariance([_invariance_counts(r) for r in sel])}
    return out


def _invariance_counts(row: dict) -> EpisodeResult:
    """The barrier-decision counts of a row, as forward_invariance reads them."""
    return EpisodeResult(row["seed"], False, "", 0.0, 0.0, 0.0, 0,
                         barrier_decisions=int(row.get("barrier_decisions", 0)),
                         positive_states=int(row.get("positive_states", 0)),
                         kept_positive=int(row.get("kept_positive", 0)),
                         empty_feasible=int(row.get("empty_feasible", 0)))


def paired(rows: list[dict], first: str, second: str, counts: list[int]) -> dict:
    """Exact McNemar test on collisions per vehicle count (evaluation.stats)."""
    out = {}
    for n in counts:
        sel = [dict(r, success=not r["collision"]) for r in rows if r["vehicles"] == n]
        if any(r["controller"] == first for r in sel) and any(r["controller"] == second for r in sel):
            out[n] = paired_failures(sel, first, second)
    return out
