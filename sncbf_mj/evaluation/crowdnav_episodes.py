"""Episodes of CrowdNav's test, scored two ways at once.

    row = crowdnav_episode(env, controller, seed=1000 + i)

- **contact** (this project's rule): a MuJoCo contact is a collision; outcomes by
  `controllers.base.classify` (a collision or control failure wins over the goal).
- **segment** (CrowdNav's rule): CrowdNav's geometric test (`CrowdNavEnv.segment_collision`)
  is the collision; the order of checks is CrowdNav's (timeout, collision, goal, with the
  time limit as CrowdNav applies it: see scenarios.crowdnav).

The episode runs until both outcomes are known: past a contact while CrowdNav's test
has not fired, or past a segment collision while no contact has happened. A robot that
keeps driving after a graze is still scored at the graze by the contact rule.
"""
from __future__ import annotations

import math

from sncbf_mj.controllers.base import Controller, classify
from sncbf_mj.scenarios.crowdnav import CrowdNavEnv

OUTCOMES = ("goal", "collision", "timeout", "control_failure", "flipped")


def crowdnav_episode(env: CrowdNavEnv, controller: Controller, seed: int) -> dict:
    """One case; a dict of both outcomes, their times [s] and the closest approaches."""
    obs = env.reset(seed=seed)
    controller.reset(obs.ego)
    contact = segment = None  # (outcome, time)
    min_clearance = min_segment = math.inf
    steps = 0
    while contact is None or segment is None:
        decision = controller.decide(obs)
        obs, info = env.step(decision.action)
        steps += 1
        min_clearance = min(min_clearance, info.clearance)
        min_segment = min(min_segment, env.segment_distance)
        if contact is None:
            outcome = classify(info, decision)
            if outcome is not None:
                contact = (outcome, info.time)
        if segment is None:
            # CrowdNav: timeout first, then collision, then goal (info.timeout marks the
            # step that ends at the limit, which CrowdNav still scores: see crowdnav.py)
            if not decision.feasible:
                segment = ("control_failure", info.time)
            elif env.segment_collision:
                segment = ("collision", info.time)
            elif info.goal_reached:
                segment = ("goal", info.time)
            elif info.timeout or not info.upright:
                segment = ("timeout" if info.upright else "flipped", info.time)
        if info.timeout or info.goal_reached or not info.upright or not decision.feasible:
            contact = contact or (classify(info, decision) or "timeout", info.time)
            segment = segment or ("timeout", info.time)
    return {"seed": seed, "case": seed - 1000 if seed >= 1000 else seed, "steps": steps,
            "outcome": contact[0], "time": contact[1], "success": contact[0] == "goal",
            "segment_outcome": segment[0], "segment_time": segment[1],
            "segment_success": segment[0] == "goal",
            "min_clearance": float(min_clearance), "min_segment_distance": float(min_segment)}


def crowdnav_summary(rows: list[dict], rule: str = "contact") -> dict:
    """CrowdNav's table row: success, collision and timeout rates and the mean
    navigation time [s] of successful episodes, under `rule` ("contact" or "segment")."""
    key, tkey = ("outcome", "time") if rule == "contact" else ("segment_outcome", "segment_time")
    n = len(rows)
    if n == 0:
        raise ValueError("crowdnav_summary needs at least one row")
    rate = lambda o: sum(r[key] == o for r in rows) / n
    times = [r[tkey] for r in rows if r[key] == "goal"]
    return {"episodes": n, "success": rate("goal"), "collision": rate("collision"),
            "timeout": rate("timeout"), "control_failure": rate("control_failure"),
            "navigation_time_s": sum(times) / len(times) if times else math.nan}
