"""The SN-CBF barrier filter: which sampled candidate actions the learned barrier admits
(paper Sec. VI).

    filt = BarrierFilter(robot, dynamics, barrier, FilterConfig(tier="margin"), control_dt)
    admission = filt.admit(obs, actions, generator)      # actions (l, m) float32

The learned dynamics predict every candidate's next state x' (one batch). The
aggregated barrier prod_j max(min(B(x', h_j), b) / b, 0), over the obstacles within the
barrier's training sensing radius, scores every (candidate, obstacle) pair in one pass
(`controllers.base.score_candidates`); b is the γ the barrier was trained with, unless
`aggregation_clip` sets it. A candidate is feasible when B_agg(x') > 0: the paper's test.

Tiers ask more of the candidates first and fall back to the next when none passes, so
they never admit nothing while something is feasible. The admitted set is the first
non-empty of

    preferred and viable,  viable,  preferred,  feasible

where "preferred" is the tier's own test ("margin": B_agg(x') >= margin; "cbf", the
discrete-time CBF condition: B_agg(x') >= (1 - alpha) B_agg(x), B_agg(x) the current
state's value against the same histories; "paper": every feasible candidate) and
"viable" means some constant continuation keeps B_agg > 0 for `viability_horizon`
seconds, the obstacles extrapolated at their last observed velocity.

With no candidate feasible the fallback acts: "fail" (the paper: stop, and the step is
a control failure), "brake" (stop and go on) or "escape" (the candidate whose smallest
unclipped B_j(x') is largest, and go on).

`enabled=False` replaces the barrier by "every candidate is safe" (B_agg = 1, nothing
scored): the nominal alone, the ablation that shows what the barrier contributes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.controllers.base import (aggregated_barrier, least_barrier, score_candidates,
                                       to_action, uniform_actions)
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation

TIERS = ("paper", "margin", "cbf")
FALLBACKS = ("fail", "brake", "escape")


@dataclass(frozen=True)
class FilterConfig:
    enabled: bool = True
    """False: every candidate is admitted and none is scored (B_agg = 1): no barrier."""
    tier: str = "paper"
    """The preferred test: "paper" (B_agg(x') > 0 only), "margin" or "cbf" (see the
    module docstring); the last two fall back to "paper" when nothing passes them."""
    margin: float = 0.3
    """Tier "margin": the aggregated barrier a preferred candidate reaches."""
    alpha: float = 0.3
    """Tier "cbf": B_agg(x') >= (1 - alpha) B_agg(x)."""
    viability_horizon: float = 0.0
    """[s] prefer candidates from which one of `viability_actions` constant actions (the
    stop action among them) keeps B_agg > 0 at every period this long (learned dynamics,
    obstacles at constant velocity; 0: off, the paper)."""
    viability_actions: int = 8
    """Constant continuation actions tried per candidate by the viability test."""
    aggregation_clip: float = 0.0
    """b of the aggregation prod_j max(min(B_j, b)/b, 0) (0: the γ the barrier was
    trained with, the paper's)."""
    fallback: str = "fail"
    """With no feasible candidate: "fail" (the paper), "brake" or "escape"."""

    def __post_init__(self):
        if self.tier not in TIERS:
            raise ValueError(f"FilterConfig.tier must be one of {TIERS}, got {self.tier!r}")
        if self.fallback not in FALLBACKS:
            raise ValueError(f"FilterConfig.fallback must be one of {FALLBACKS}, got "
                             f"{self.fallback!r}")
        check_real("FilterConfig.margin", self.margin, low=0.0, high=1.0)
        check_real("FilterConfig.alpha", self.alpha, low=0.0, high=1.0)
        check_real("FilterConfig.viability_horizon", self.viability_horizon, low=0.0)
        check_int("FilterConfig.viability_actions", self.viability_actions, low=1)
        check_real("FilterConfig.aggregation_clip", self.aggregation_clip, low=0.0)


@dataclass
class Admission:
    """What the filter made of one step's candidates."""

    next_states: torch.Tensor
    """(l, n) predicted next states x'."""
    barrier: torch.Tensor
    """(l,) aggregated barrier B_agg(x') (ones when the filter is off)."""
    admitted: torch.Tensor
    """(l,) bool: the candidates the nominal may choose from (empty with a fallback)."""
    fallback: np.ndarray | None = None
    """The action applied when nothing was feasible (None otherwise)."""
    failed: bool = False
    """True when nothing was feasible and the fallback is "fail": a control failure."""


class BarrierFilter:
    def __init__(self, robot: Robot, dynamics: DynamicsModel, barrier, config: FilterConfig,
                 control_dt: float | None = None):
        """barrier: an SNCBF or ensemble (its `trained_with` gives b and the sensing
        radius), or None when the filter is off. control_dt [s]: the period between
        history entries (needed by the viability test)."""
        if config.enabled and barrier is None:
            raise ValueError("an enabled barrier filter needs a barrier")
        if config.viability_horizon and control_dt is None:
            raise ValueError("FilterConfig.viability_horizon > 0 needs the control period: "
                             "pass control_dt (the scenario's config.control_dt)")
        self.robot, self.dynamics, self.barrier, self.config = robot, dynamics, barrier, config
        self.control_dt = control_dt
        self.b_clip = (config.aggregation_clip or barrier.trained_with.gamma) if barrier is not None else 1.0
        self.sensing_radius = barrier.trained_with.sensing_radius if barrier is not None else 0.0

    def admit(self, obs: Observation, actions: torch.Tensor, gen: torch.Generator) -> Admission:
        """Score candidate actions (l, m) from `obs`; `gen` draws the viability test's
        continuations."""
        state, histories = obs.ego, obs.obstacles_world
        if not self.config.enabled:
            nxt = self.dynamics.predict(torch.as_tensor(state, dtype=torch.float32), actions)
            return Admission(nxt, torch.ones(len(actions)), torch.ones(len(actions), dtype=torch.bool))
        nxt, agg = score_candidates(self.dynamics, self.barrier, state, histories, actions,
                                    self.sensing_radius, self.b_clip)
        feasible = agg > 0
        c = self.config
        viable = (self.viable(state, histories, nxt, gen) & feasible
                  if c.viability_horizon and feasible.any() else None)
        preferred = self.preferred(state, histories, agg) & feasible if c.tier != "paper" else None
        tiers = [preferred & viable] if viable is not None and preferred is not None else []
        tiers += [m for m in (viable, preferred) if m is not None]
        admitted = next((m for m in tiers if m.any()), feasible)
        if admitted.any():
            return Admission(nxt, agg, admitted)
        if c.fallback == "escape":  # the least unsafe candidate
            least = least_barrier(self.barrier, nxt, state, histories, self.sensing_radius)
            action = to_action(self.robot, actions[int(torch.argmax(least))])
        else:
            action = self.robot.stop_action(state)
        return Admission(nxt, agg, admitted, fallback=action, failed=c.fallback == "fail")

    def preferred(self, state: np.ndarray, histories: np.ndarray, agg: torch.Tensor) -> torch.Tensor:
        """(l,) bool: the candidates the tier prefers (every feasible one for "paper")."""
        c = self.config
        if c.tier == "margin":
            return agg >= c.margin
        if c.tier == "cbf":
            return agg >= (1.0 - c.alpha) * self.current_value(state, histories)
        return agg > 0

    @torch.no_grad()
    def viable(self, state: np.ndarray, histories: np.ndarray, nxt: torch.Tensor,
               gen: torch.Generator) -> torch.Tensor:
        """(l,) bool: candidates (predicted next states nxt (l, n)) from which some constant
        continuation keeps B_agg > 0 for the viability horizon, the histories (N, k, 4)
        extrapolated at constant velocity."""
        c, robot = self.config, self.robot
        L, n = nxt.shape
        K = c.viability_actions
        stop = torch.as_tensor(robot.stop_action(state), dtype=torch.float32)[None]
        cont = torch.cat([uniform_actions(robot, (K - 1,), gen), stop])  # (K, m)
        x = nxt[:, None].expand(L, K, n).reshape(L * K, n)
        a = cont[None].expand(L, K, cont.shape[1]).reshape(L * K, -1)
        h = np.array(histories, dtype=np.float64)
        ok = torch.ones(L * K, dtype=torch.bool)
        for _ in range(max(1, int(round(c.viability_horizon / self.control_dt)))):
            h = extrapolate(h, self.control_dt)
            x = self.dynamics.predict(x, a)
            ok &= aggregated_barrier(self.barrier, x, state, h, self.sensing_radius,
                                     self.b_clip) > 0
        return ok.reshape(L, K).any(dim=1)

    def current_value(self, state: np.ndarray, histories: np.ndarray) -> float:
        """B_agg of the current state against the current histories (same frame)."""
        x = torch.as_tensor(state, dtype=torch.float32)[None]
        return float(aggregated_barrier(self.barrier, x, state, histories, self.sensing_radius,
                                        self.b_clip)[0])


def extrapolate(histories: np.ndarray, dt: float) -> np.ndarray:
    """(N, k, 4) histories one period on: each drops its oldest entry and gains one at its
    last position + last velocity * dt, with that velocity."""
    last = histories[:, -1:].copy()
    last[..., :2] += dt * last[..., 2:]
    return np.concatenate([histories[:, 1:], last], axis=1)
