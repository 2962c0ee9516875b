"""A teacher controller's demonstrations in the RL observation, for behaviour cloning.

    demos = collect_demonstrations(ScenarioSpec("car", 6, "crossing"), teacher, seeds,
                                   interface=dict(nearest=6, history=4, sensing_radius=5.0))
    demos["ego"], demos["goal"], ...    (N, ...) the RLInterface observation before each step
    demos["action"]                     (N, action_dim) the teacher's action, normalised to [-1, 1]
    demos["episode"]                    (N,) index into `seeds`
    demos["outcome"]                    (len(seeds),) each episode's outcome ("goal", ...)

The teacher is any registered controller (a ControllerSpec); it sees the scenario's full
Observation, as it does when it is evaluated, while the recorded observation is the
fixed-size one a policy network sees (scenarios.rl_interface). Episode e starts from
env.reset(seeds[e]), so the same seeds give the same demonstrations.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sncbf_mj.controllers.base import classify
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
from sncbf_mj.scenarios.rl_interface import RLInterface

ACTION_TOLERANCE = 1e-6
"""A teacher's action may sit this far outside [-1, 1] after normalisation (rounding)."""


def collect_demonstrations(scenario: ScenarioSpec, teacher: ControllerSpec,
                           seeds: Sequence[int], interface: dict | None = None) -> dict:
    """The teacher's steps over the episodes env.reset(seed) for seed in `seeds`;
    interface: RLInterface keyword settings (nearest, history, sensing_radius, ...)."""
    if len(seeds) == 0:
        raise ValueError("collect_demonstrations: no seeds given; pass at least one reset seed")
    env = scenario.make(teacher.history_len(scenario.robot))
    iface = RLInterface(env.robot, **(interface or {}))
    columns: dict[str, list] = {}
    outcomes = []
    for e, seed in enumerate(seeds):
        obs = env.reset(seed=int(seed))
        controller = teacher.build(env, int(seed))
        controller.reset(obs.ego)
        while True:
            decision = controller.decide(obs)
            row = iface.observation(obs, env.n_movers)
            action = iface.to_normalised(decision.action)
            if np.any(np.abs(action) > 1.0 + ACTION_TOLERANCE):
                raise ValueError(f"teacher {teacher.row_name!r} applied {decision.action}, outside "
                                 f"the robot's action box; it cannot be cloned into [-1, 1]")
            row["action"] = np.clip(action, -1.0, 1.0).astype(np.float32)  # rounding only
            row["episode"] = e
            for k, v in row.items():
                columns.setdefault(k, []).append(v)
            obs, info = env.step(decision.action)
            outcome = classify(info, decision)
            if outcome is not None:
                outcomes.append(outcome)
                break
    out = {k: np.stack(v) if k != "episode" else np.asarray(v, dtype=np.int64)
           for k, v in columns.items()}
    out["outcome"] = np.asarray(outcomes)
    return out


def merge_demonstrations(parts: Sequence[dict]) -> dict:
    """Concatenate demonstration sets (episode indices offset, in order)."""
    if not parts:
        raise ValueError("merge_demonstrations: nothing to merge")
    out = {k: [] for k in parts[0]}
    offset = 0
    for p in parts:
        for k, v in p.items():
            out[k].append(v + offset if k == "episode" else v)
        offset += len(p["outcome"])
    return {k: np.concatenate(v) for k, v in out.items()}
