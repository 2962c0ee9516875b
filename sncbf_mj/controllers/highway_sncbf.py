"""SN-CBF on the highway: score the six meta-actions with the learned dynamics and the
per-vehicle barrier, drive the feasible one with the most progress (paper Sec. VII,
"we discretize the action space so that the comparison can be made with DQN").

Each decision, for every meta-action a (scenarios.meta_actions, BRAKE included):
    u_a   = (target lane centre - y, target speed) after a       (the driver's targets)
    x'_a  = f(x, u_a)                                            learned dynamics, 1 s ahead
    B_aj  = B(x'_a, h_j), ref = x'_a's own pose (frame "candidate"; frame "current":
            the ego's pose now), for each vehicle j within the barrier's sensing
            radius;  A_a = prod_j max(min(B_aj, b) / b, 0)
With an ensemble of barriers, B_aj is the members' minimum (SNCBFEnsemble rule "min").
Feasible: A_a > 0 with B_aj - margin in the product. The applied action is the feasible
one with the largest predicted forward progress x'_a[0] - x[0], less `lane_change_cost`
metres for a lane change (so the car does not weave for centimetres of predicted
progress); with none feasible, the one with the largest min_j B_aj (a fallback, not a
control failure: the paper's table counts collisions).

The controller knows the road's lane centres (a map) and reads its own driver's targets
from the observation; it knows nothing of the traffic's model (IDM/MOBIL) and never calls
analytic dynamics. Registered as "highway_sncbf" for meta-action scenarios.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sncbf_mj.controllers.base import Decision, register_controller, sensed
from sncbf_mj.models.aggregate import aggregate
from sncbf_mj.models.barrier import SNCBF
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.models.ensemble import SNCBFEnsemble
from sncbf_mj.scenarios.meta_actions import META_ACTIONS, apply_meta_action

FRAMES = ("candidate", "current")
"""Where the barrier's reference frame sits for a candidate: at its own predicted pose
(the default), or at the ego's pose now."""


def check_frame(setting: str, frame: str) -> None:
    if frame not in FRAMES:
        raise ValueError(f"{setting} must be one of {FRAMES}, got {frame!r}")


@dataclass
class HighwayDecision(Decision):
    """Decision, with every meta-action's scores."""

    candidate_feasible: np.ndarray | None = None
    """(6,) bool: meta-actions whose aggregated barrier is > 0."""
    aggregate: np.ndarray | None = None
    """(6,) each meta-action's aggregated barrier."""
    progress: np.ndarray | None = None
    """(6,) [m] each meta-action's predicted forward progress."""


class HighwaySNCBFController:
    """`reset(state)`, `decide(obs) -> HighwayDecision` (obs: scenarios.highway's
    HighwayObservation); `lanes_y` (lanes,) [m] the road's lane centres."""

    def __init__(self, dynamics: DynamicsModel, barrier: SNCBF | list[SNCBF], lanes_y,
                 margin: float = 0.0, lane_change_cost: float = 2.0, frame: str = FRAMES[0]):
        """barrier: one SN-CBF, several (an ensemble under the rule "min": B_aj is the
        members' minimum), or an SNCBFEnsemble; frame: one of FRAMES."""
        check_frame("the highway SN-CBF frame", frame)
        self.frame = frame
        if isinstance(barrier, (list, tuple)):
            if len({(b.trained_with.gamma, b.trained_with.sensing_radius) for b in barrier}) != 1:
                raise ValueError("ensemble members must share the training gamma and sensing radius")
            barrier = barrier[0] if len(barrier) == 1 else SNCBFEnsemble(list(barrier), rule="min")
        self.barrier = barrier
        self.dynamics, self.margin = dynamics, margin
        self.lanes_y = np.asarray(lanes_y, dtype=float)
        self.lane_change_cost = lane_change_cost
        self.b_clip = barrier.trained_with.gamma
        self.radius = barrier.trained_with.sensing_radius

    def reset(self, state: np.ndarray) -> None:
        """Nothing carries over between decisions."""

    @torch.no_grad()
    def decide(self, obs) -> HighwayDecision:
        x, lanes = obs.ego, len(self.lanes_y)
        targets = [apply_meta_action(obs.targets, a, lanes, float(x[3])) for a in range(len(META_ACTIONS))]
        u = np.array([[self.lanes_y[t.lane] - x[1], t.speed] for t in targets])
        changes = np.array([t.lane != obs.targets.lane for t in targets])
        xt = torch.as_tensor(x, dtype=torch.float32)
        nxt = self.dynamics.predict(xt, torch.as_tensor(u, dtype=torch.float32))  # (6, 7)
        progress = (nxt[:, 0] - xt[0]).numpy()
        h = obs.obstacles_world
        near = np.flatnonzero(sensed(h, x, self.radius))
        if len(near):
            # frame "candidate": ref = each candidate's own pose, since one decision moves
            # the car about 25 m, far beyond the training's reference jitter (0.3 m)
            A, P = len(nxt), len(near)
            ht = torch.as_tensor(h[near], dtype=torch.float32)
            xs, hs = nxt.repeat_interleave(P, 0), ht.repeat(A, 1, 1)
            ref = xt[:3].expand(A * P, 3) if self.frame == "current" else None
            b = self.barrier(xs, hs, ref).reshape(A, P)
            agg = aggregate(b - self.margin, self.b_clip).numpy()
            worst = b.min(dim=1).values.numpy()
        else:
            agg, worst = np.ones(len(u)), np.full(len(u), np.inf)
        feasible = agg > 0
        if feasible.any():
            score = progress - self.lane_change_cost * changes
            action = int(np.argmax(np.where(feasible, score, -np.inf)))
        else:
            action = int(np.argmax(worst))
        return HighwayDecision(action, True, int(feasible.sum()), float(agg[action]),
                               kept=bool(feasible.any()), candidate_feasible=feasible,
                               aggregate=agg, progress=progress)


@register_controller("highway_sncbf", actions="meta")
def highway_sncbf(scenario, *, generator=None, checkpoints: str | tuple = (), margin: float = 0.0,
                  lane_change_cost: float = 2.0, frame: str = FRAMES[0]) -> HighwaySNCBFController:
    """checkpoints: highway SN-CBF checkpoint path(s) (models.highway_checkpoint; a tuple
    or a comma-separated string), deployed together: the first one's dynamics, every
    one's barrier (their minimum). The sampling generator is unused (no sampling)."""
    from sncbf_mj.models.highway_checkpoint import load_highway
    paths = checkpoints.split(",") if isinstance(checkpoints, str) else list(checkpoints)
    if not paths or not all(paths):
        raise ValueError("highway_sncbf needs checkpoints=: highway SN-CBF checkpoint path(s) "
                         "(checkpoints/highway_sncbf.pt, made by python -m experiments.highway --train)")
    loaded = [load_highway(p) for p in paths]
    return HighwaySNCBFController(loaded[0][0], [b for _, b, _ in loaded], scenario.lanes_y,
                                  margin=margin, lane_change_cost=lane_change_cost, frame=frame)
