"""Why was the learned set empty? At each control failure of a barrier-filter controller,
whether each sensed obstacle alone admits an action.

At the state of the failing decision, a dense sample of actions goes through the
controller's own learned dynamics and barrier. Per sensed obstacle j, max_u B_j(x'_u):
its best action alone. A **composition** failure is one where every obstacle alone
admits some action (each max_u B_j > 0) but no action is admitted by all of them
(max_u min_j B_j <= 0): the per-obstacle barriers are each satisfiable, their product is
not. A **single** failure is one where some obstacle alone admits no action. This is the
decomposability question of the paper's Sec. IV asked of the deployed set.
"""
from __future__ import annotations

import numpy as np
import torch

from sncbf_mj.controllers.base import sensed, sensed_barrier, uniform_actions
from sncbf_mj.evaluation.failures import replay_episode
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec

KINDS = ("composition", "single")


@torch.no_grad()
def empty_set_anatomy(barrier_filter, obs, gen: torch.Generator, actions: int = 4096) -> dict:
    """For a BarrierFilter and the Observation of a decision: {'sensed', 'nearest_m',
    'best_each' (per sensed obstacle, max_u B_j(x'_u)), 'best_common' (max_u min_j B_j),
    'kind'} over `actions` uniform actions and the stop action (None kind: some action is
    admitted by every obstacle, the set is not empty at this density of actions)."""
    f = barrier_filter
    state, hist = obs.ego, obs.obstacles_world
    stop = torch.as_tensor(f.robot.stop_action(state), dtype=torch.float32)[None]
    acts = torch.cat([uniform_actions(f.robot, (actions,), gen), stop])
    nxt = f.dynamics.predict(torch.as_tensor(state, dtype=torch.float32), acts)
    b = sensed_barrier(f.barrier, nxt, state, hist, f.sensing_radius)
    if b is None:
        return {"sensed": 0, "nearest_m": None, "best_each": [], "best_common": None, "kind": None}
    near = sensed(hist, state, f.sensing_radius)
    dist = np.linalg.norm(hist[near, -1, :2] - f.robot.position(state), axis=1)
    best_each = b.max(dim=0).values
    common = float(b.min(dim=1).values.max())
    kind = None if common > 0 else ("composition" if bool((best_each > 0).all()) else "single")
    return {"sensed": int(near.sum()), "nearest_m": float(dist.min()),
            "best_each": [round(float(v), 4) for v in best_each],
            "best_common": round(common, 4), "kind": kind}


def analyse_empty_sets(scenario: ScenarioSpec, controller: ControllerSpec, rows: list[dict],
                       actions: int = 4096, seed: int = 0) -> dict:
    """Every control failure of `controller` (a barrier-filter controller) in `rows`,
    replayed exactly: its anatomy at the failing decision (`empty_set_anatomy`) and the
    robot's speed there [m/s]; counts per kind."""
    found = []
    gen = torch.Generator().manual_seed(seed)
    for r in rows:
        if r["controller"] != controller.row_name or r["outcome"] != "control_failure":
            continue
        env, ctrl, worlds, last_obs, _ = replay_episode(scenario, controller, r["seed"], r["episode"])
        if not hasattr(ctrl, "filter"):
            raise ValueError(f"{controller.row_name}: control failures are analysed for "
                             f"barrier-filter controllers only, not {type(ctrl).__name__}")
        env.set_world_state(worlds[-1])
        speed = float(np.linalg.norm(env.robot.world_velocity(env.data)))
        found.append({"seed": r["seed"], "episode": r["episode"], "steps": len(worlds),
                      "speed": round(speed, 3), **empty_set_anatomy(ctrl.filter, last_obs, gen, actions)})
    return {"controller": controller.row_name, "control_failures": len(found),
            **{kind: sum(f["kind"] == kind for f in found) for kind in KINDS},
            "episodes": found}
