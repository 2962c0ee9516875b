"""Performance during training, on fixed test episodes (paper Fig. 4, plot 1).

The deployed controller (controllers.compositions.DEPLOYED: the SN-CBF filter over the
deployed planner) with the barrier as it is now, on a fixed set of episodes at the
deployment density, with the learned set's measured invariance beside its failure rate:
episode e resets with seed e, in the training arena with `pedestrians` pedestrians.
A failure is any outcome but the goal (controllers.base.classify, the rule every
evaluation uses). Its randomness (resets, candidate sampling) never touches the
trainer's generator, so testing leaves the training run unchanged.
"""
from __future__ import annotations

import numpy as np
import torch

from sncbf_mj.controllers.base import classify
from sncbf_mj.controllers.compositions import DEPLOYED
from sncbf_mj.controllers.sncbf import SNCBFController
from sncbf_mj.scenarios.arenas import get_arena


@torch.no_grad()
def deployed_test(model, dynamics, robot: str, arena: str, pedestrians: int, episodes: int,
                  history_len: int) -> dict:
    """The deployed controller with `model` on the fixed test episodes: its failure rate,
    and the learned set's measured invariance (evaluation.episodes.forward_invariance's
    quantities): of decisions at states the previous decision predicted B_agg > 0 for,
    the share with some candidate keeping it ("forward_invariance"); empty feasible sets
    per 100 decisions."""
    # in CrowdNav's scene, seeds 0.. are its validation cases, not its test cases
    env = get_arena(arena).make_env(robot, pedestrians, history_len=history_len)
    was_training = model.training
    model.eval()
    failures, counts = 0, np.zeros(4)  # decisions, positive, kept, empty
    for e in range(episodes):
        obs = env.reset(seed=e)
        ctrl = SNCBFController(env.robot, dynamics, model, DEPLOYED, torch.Generator().manual_seed(e),
                               control_dt=env.config.control_dt,
                               obstacle_radius=env.obstacle_radius())
        ctrl.reset(obs.ego)
        outcome, previous = None, None
        while outcome is None:
            d = ctrl.decide(obs)
            positive = previous is not None and previous.barrier > 0
            counts += (1, positive, positive and d.kept, not d.kept)
            previous = d
            obs, info = env.step(d.action)
            outcome = classify(info, d)
        failures += outcome != "goal"
    model.train(was_training)
    ratio = lambda a, b: float(a / b) if b else float("nan")
    return {"failure_rate": failures / max(episodes, 1),
            "forward_invariance": ratio(counts[2], counts[1]),
            "empty_per_100": 100.0 * ratio(counts[3], counts[0])}


def epochs_to_test(epochs: int, every: int) -> set[int]:
    """Phase-1 epochs (0-based) after which to test: every `every`, and the last."""
    if every <= 0:
        return set()
    return set(range(every - 1, epochs, every)) | {epochs - 1}


