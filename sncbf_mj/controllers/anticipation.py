"""What the SN-CBF ranking looks ahead along: held actions and goal-approach plans.

Everything runs through the learned dynamics (batched, one pass per period); obstacles
move on at their last observed velocity (constant-velocity prediction, as S-MPC's; how
they really move stays unknown). Positions are planar [m], times in control periods dt.

- `held_positions`: each candidate's action held for H periods from x'.
- `approach_plans`: each candidate held for `hold` periods, then each of a few second
  actions (the corners and edge midpoints of the action box, or the candidate itself)
  to the plan's end: a two-segment tree, enough for a car to back out of a goal that
  lies inside its turning circle. The planner ends the plans early once no later
  period can change which candidate it chooses (an exact bound: CostPlanner.arrival).
- `arrival`: a plan's soonest close approach to the goal, min_t |p_t - goal| + price t dt.
- `path_clearance`: the smallest centre distance between a path and each obstacle,
  segment by segment (closest approach within each period), up to a given period.
- `within_reach`: the obstacles that can come within a distance of some path at all (a
  bound that never drops one that does), so that a dense crowd costs what its near part does.
"""
from __future__ import annotations

import torch

from sncbf_mj.controllers.potential import closest_approach
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.robots.base import Robot


@torch.no_grad()
def held_states(dynamics: DynamicsModel, x: torch.Tensor, actions: torch.Tensor,
                periods: int) -> torch.Tensor:
    """(B, periods + 1, n): states x (B, n) and the `periods` states after them while each
    holds its action (B, m)."""
    out = [x]
    for _ in range(periods):
        x = dynamics.predict(x, actions)
        out.append(x)
    return torch.stack(out, dim=1)


def held_positions(dynamics: DynamicsModel, nxt: torch.Tensor, actions: torch.Tensor,
                   periods: int) -> torch.Tensor:
    """(l, periods + 1, 2): x' (nxt (l, n)) and the `periods` positions after it while each
    candidate holds its action (l, m)."""
    return held_states(dynamics, nxt, actions, periods)[..., :2]


def second_actions(robot: Robot) -> torch.Tensor:
    """(9, m) the action box's corners, edge midpoints and centre (2-d action boxes)."""
    lo = torch.as_tensor(robot.action_low, dtype=torch.float32)
    hi = torch.as_tensor(robot.action_high, dtype=torch.float32)
    if len(lo) != 2:
        raise ValueError(f"goal-approach plans need a 2-d action box, {robot.name} has {len(lo)}")
    levels = torch.stack([lo, 0.5 * (lo + hi), hi])  # (3, 2)
    a, b = torch.meshgrid(levels[:, 0], levels[:, 1], indexing="ij")
    return torch.stack([a.reshape(-1), b.reshape(-1)], dim=1)


@torch.no_grad()
def approach_plans(dynamics: DynamicsModel, nxt: torch.Tensor, actions: torch.Tensor,
                   second: torch.Tensor, hold: int, periods: int, done=None) -> torch.Tensor:
    """(l, K + 1, T, 2) positions p_1 .. p_T (p_1 = x', nxt (l, n)) of the plans that hold
    each candidate (l, m) until period `hold`, then apply each of the K second actions
    (K, m), or keep holding (the last plan). T = periods, unless `done`, called with the
    positions so far from T = hold on, returns True earlier (the plans end there)."""
    L, n = nxt.shape
    K = len(second) + 1
    first = held_states(dynamics, nxt, actions, hold - 1)  # p_1 .. p_hold
    positions = first[:, None, :, :2].expand(L, K, hold, 2)
    if periods == hold or (done is not None and done(positions)):
        return positions
    acts = torch.cat([second[None].expand(L, K - 1, -1), actions[:, None]], dim=1).reshape(L * K, -1)
    x = first[:, None, -1].expand(L, K, n).reshape(L * K, n)
    rest = []
    for t in range(hold, periods):
        x = dynamics.predict(x, acts)
        rest.append(x[:, :2].reshape(L, K, 1, 2))
        if done is not None and t + 1 < periods and done(torch.cat([positions, *rest], dim=2)):
            break
    return torch.cat([positions, *rest], dim=2)


def arrival(plans: torch.Tensor, goal: torch.Tensor, price: float, dt: float):
    """Soonest close approach of plans (l, K, H, 2) to goal (2,): returns (cost (l,) [m],
    the best plan's positions (l, H, 2), its best period index (l,), 0 for p_1), with
    cost = min over plans and t = 1 .. H of |p_t - goal| + price [m/s] x t dt."""
    L, K, H, _ = plans.shape
    t = torch.arange(1, H + 1, dtype=plans.dtype) * dt
    cost = torch.linalg.norm(plans - goal, dim=-1) + price * t  # (l, K, H)
    per_plan, when = cost.min(dim=2)
    best, k = per_plan.min(dim=1)
    rows = torch.arange(L)
    return best, plans[rows, k], when[rows, k]


def path_clearance(path: torch.Tensor, centres: torch.Tensor, walking: torch.Tensor,
                   dt: float, until: torch.Tensor | None = None) -> torch.Tensor:
    """[m] (l, P) smallest centre distance between paths (l, H, 2), sampled every period
    dt [s] from their first point, and obstacles at centres (P, 2) at that first point's
    time walking at (P, 2) [m/s]; each path segment moves at constant velocity. until
    (l,) int: only the segments before path index `until` count, and the first point
    always does (None: every segment)."""
    best = torch.linalg.norm(path[:, 0, None] - centres[None], dim=-1)
    here = centres
    for j in range(path.shape[1] - 1):
        d = closest_approach(path[:, j], (path[:, j + 1] - path[:, j]) / dt, here, walking, dt)
        if until is not None:
            d = d.masked_fill((until <= j)[:, None], torch.inf)
        best = torch.minimum(best, d)
        here = here + dt * walking
    return best


def within_reach(path: torch.Tensor, centres: torch.Tensor, walking: torch.Tensor, dt: float,
                 reach: float) -> torch.Tensor:
    """(P,) bool: the obstacles at centres (P, 2) at the paths' first time, walking at
    (P, 2) [m/s], that may come within centre distance `reach` [m] of some point of the
    paths (l, H, 2) sampled every dt [s], segments included. A lower bound on each
    distance (from the paths' farthest reach around their first point) is tested, so no
    obstacle that does come that close is ever dropped."""
    origin = path[0, 0]
    extent = torch.linalg.norm(path - origin, dim=-1).max()
    span = (path.shape[1] - 1) * dt
    lower = (torch.linalg.norm(centres - origin, dim=-1) - extent
             - torch.linalg.norm(walking, dim=-1) * span)
    return lower < reach + 1e-3
