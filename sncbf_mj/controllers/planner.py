"""Nominals: what chooses among the candidates the barrier filter admits.

Two kinds, behind one method `rank(obs, actions, admission) -> (l,) cost` (the
controller applies the admitted candidate of least cost):

- `CostPlanner(PlannerConfig)`: a planner made of cost terms on each candidate's
  predicted next state x'. With every term off it is the paper's ranking (Sec. VI): the
  goal distance of x'. Its terms, each off by default:
    goal look-ahead   acceleration-commanded robots rank by the goal distance of
                      x' + (T / dt) (x' - x);
    safety weight     + w (1 - B_agg(x'));
    repulsion         + an S-PFM repulsion at each obstacle's closest approach within T
                      seconds (`RepulsionConfig`);
    goal approach     within a radius of the goal, the soonest close approach of each
                      candidate's two-segment plans replaces the goal distance
                      (`ApproachConfig`, `controllers.anticipation`);
    route field       + the detour of a cost-to-go grid round the sensed crowd
                      (`controllers.route_field`);
    speed cap         candidates whose one-step speed |x' - x| / dt exceeds a cap rank
                      after every candidate within it, by their excess.
- `ProposalNominal(propose)`: any controller (the goal-seeker, a PPO policy) proposes an
  action, which joins the candidates; the admitted candidate nearest it in normalised
  action space is applied, so an admitted proposal is applied unchanged. This is the
  nominal u_ref + safety filter split of the neural CBF literature.

Every time setting is in seconds, whatever the control period.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import torch

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.controllers.anticipation import (approach_plans, arrival, held_positions,
                                               path_clearance, second_actions, within_reach)
from sncbf_mj.controllers.barrier_filter import Admission
from sncbf_mj.controllers.potential import (PotentialConfig, closest_approach,
                                            repulsion as repulsive_potential,
                                            repulsion_of_distance)
from sncbf_mj.controllers.route_field import RouteField, RouteFieldConfig
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation


@dataclass(frozen=True)
class RepulsionConfig:
    eta: float = 0.0
    """[m^3] eta of the term eta * sum_j (1/d_j - 1/influence)^2 over obstacles within the
    influence, d_j the predicted clearance to obstacle j (S-PFM's term). 0: off."""
    horizon: float = 0.0
    """[s] T > 0: d_j is the clearance at the closest approach within T s, obstacle j at
    its last observed velocity; 0: the clearance at x' (S-PFM's term)."""
    held_action: bool = False
    """With T > 0: the candidate moves on by holding its action for T through the learned
    dynamics (period by period) instead of at its one-step velocity (x' - x) / dt."""
    influence: float = PotentialConfig.influence
    """[m] clearance beyond which the term is 0."""
    goal_fade: float = 0.0
    """[m] within this goal distance the term is scaled by goal distance / fade, so that it
    vanishes at the goal. 0: off."""

    def __post_init__(self):
        check_real("RepulsionConfig.eta", self.eta, low=0.0)
        check_real("RepulsionConfig.horizon", self.horizon, low=0.0)
        check_real("RepulsionConfig.influence", self.influence, low=0.0, low_open=True)
        check_real("RepulsionConfig.goal_fade", self.goal_fade, low=0.0)
        if self.held_action and not self.horizon:
            raise ValueError("RepulsionConfig.held_action needs horizon > 0: it says how long "
                             "the action is held")
        if self.horizon and not self.eta:
            raise ValueError("RepulsionConfig.horizon > 0 needs eta > 0: the horizon only "
                             "shapes the repulsion term")


@dataclass(frozen=True)
class ApproachConfig:
    radius: float = 0.0
    """[m] within this distance of the goal each admitted candidate is held for `hold`,
    then one of nine second actions (or the same one) to `horizon`, through the learned
    dynamics; its cost is the best plan's min over t of (goal distance at t + speed x t).
    A car whose goal lies inside its turning circle otherwise circles beside it. 0: off."""
    hold: float = 0.5
    """[s] how long each plan holds the candidate's action."""
    horizon: float = 2.5
    """[s] length of the plans."""
    speed: float = 0.5
    """[m/s] the price of time: arriving t seconds later must come this much closer per
    second to be preferred."""
    candidates: int = 128
    """At most this many admitted candidates get plans and can be chosen (the previous and
    the stop action, then random ones in the order drawn). 0: every admitted one. 128,
    every study's l, leaves their choices as they are and bounds the cost at larger l."""

    def __post_init__(self):
        check_real("ApproachConfig.radius", self.radius, low=0.0)
        check_real("ApproachConfig.hold", self.hold, low=0.0, low_open=True)
        check_real("ApproachConfig.horizon", self.horizon, low=self.hold, fix="at least hold")
        check_real("ApproachConfig.speed", self.speed, low=0.0)
        check_int("ApproachConfig.candidates", self.candidates, low=0,
                  fix="0 (every admitted candidate) or a positive count")


@dataclass(frozen=True)
class PlannerConfig:
    goal_lookahead: float = 0.0
    """[s] for robots whose action sets an acceleration (Robot.commands_acceleration),
    rank by the goal distance of x' extrapolated this long at its one-step velocity: such
    a robot moves almost the same distance in one period whatever it does, so the
    one-step ranking just keeps speeding up toward the goal. 0: the paper's x'."""
    safety_weight: float = 0.0
    """[m] + safety_weight (1 - B_agg(x')): trade progress for a high aggregated barrier
    (0: the paper's nearest goal)."""
    repulsion: RepulsionConfig = field(default_factory=RepulsionConfig)
    approach: ApproachConfig = field(default_factory=ApproachConfig)
    route: RouteFieldConfig | None = None
    """A route field whose detour joins each candidate's goal distance (None: off)."""
    speed_cap: float = 0.0
    """[m/s] candidates whose one-step speed |x' - x| / dt (through the learned dynamics)
    exceeds this rank after every candidate within it, the least excess first; a planner
    term, not the barrier's (0: off)."""

    def __post_init__(self):
        check_real("PlannerConfig.goal_lookahead", self.goal_lookahead, low=0.0)
        check_real("PlannerConfig.speed_cap", self.speed_cap, low=0.0)
        check_real("PlannerConfig.safety_weight", self.safety_weight, low=0.0)


OVER_CAP = 1e6
"""The cost from which candidates over PlannerConfig.speed_cap rank (above any other)."""


def periods(seconds: float, dt: float) -> int:
    """Whole control periods in `seconds` (at least 1)."""
    return max(1, int(round(seconds / dt)))


class CostPlanner:
    """Ranks candidates by the cost terms of a PlannerConfig (module docstring)."""

    proposal = None
    early_stop = True
    """End goal-approach plans once no later period can change the choice (exact; False:
    full-length plans, the reference the tests compare with)."""

    def __init__(self, robot: Robot, dynamics: DynamicsModel, config: PlannerConfig,
                 control_dt: float | None, obstacle_radius: float):
        c = config
        if (c.repulsion.horizon or c.approach.radius or c.goal_lookahead
                or c.speed_cap) and control_dt is None:
            raise ValueError("a planner with a horizon needs the control period: pass "
                             "control_dt (the scenario's config.control_dt)")
        self.robot, self.dynamics, self.config = robot, dynamics, config
        self.control_dt, self.obstacle_radius = control_dt, obstacle_radius
        self.lookahead = (c.goal_lookahead / control_dt
                          if c.goal_lookahead and robot.commands_acceleration else 0.0)
        self.second_actions = second_actions(robot) if c.approach.radius else None
        self.route = RouteField(c.route) if c.route is not None else None

    def rank(self, obs: Observation, actions: torch.Tensor, adm: Admission) -> torch.Tensor:
        """(l,) cost of every candidate; +inf where it cannot be chosen."""
        c, state, nxt, agg = self.config, obs.ego, adm.next_states, adm.barrier
        aim = nxt[:, :2]
        if self.lookahead:
            aim = aim + self.lookahead * (nxt[:, :2] - torch.as_tensor(state[:2], dtype=torch.float32))
        goal = torch.as_tensor(obs.goal, dtype=torch.float32)
        to_goal = torch.linalg.norm(aim - goal, dim=1)
        if c.approach.radius and np.linalg.norm(state[:2] - obs.goal) < c.approach.radius:
            rows = planned_rows(adm.admitted, c.approach.candidates)
            fixed = c.safety_weight * (1.0 - agg[rows]) if c.safety_weight else None
            cost, *plan = self.arrival(obs, nxt[rows], actions[rows], goal, to_goal[rows], fixed)
        else:
            rows, cost, plan = slice(None), to_goal, None
            if self.route is not None:
                last = obs.obstacles_world[:, -1]
                self.route.build(state[:2], obs.goal, last[:, :2], last[:, 2:4],
                                 self.obstacle_radius + self.robot.radius)
                cost = cost + self.route.excess(nxt[:, :2])
        if c.safety_weight:
            cost = cost + c.safety_weight * (1.0 - agg[rows])
        if c.repulsion.eta:
            cost = cost + self.repulsion_term(state, nxt[rows], obs.obstacles_world[:, -1],
                                              to_goal[rows], actions[rows], plan)
        if c.speed_cap:
            here = torch.as_tensor(state[:2], dtype=torch.float32)
            excess = (torch.linalg.norm(nxt[rows, :2] - here, dim=1) / self.control_dt
                      - c.speed_cap).clamp_min(0.0)
            cost = torch.where(excess > 0, OVER_CAP + excess, cost)
        rank = torch.full_like(to_goal, torch.inf)
        rank[rows] = cost
        return rank

    def repulsion_term(self, state: np.ndarray, nxt: torch.Tensor, last: np.ndarray,
                       to_goal: torch.Tensor | None = None,
                       actions: torch.Tensor | None = None, plan=None) -> torch.Tensor:
        """The repulsion term for predicted next states nxt (l, n) against the obstacles'
        last observed (P, 4) states (x, y, vx, vy); returns (l,). to_goal (l,) [m]: for
        goal_fade; actions (l, m): for held_action; plan: (positions (l, H, 2), arrival
        index (l,)) of each candidate's goal-approach plan, looked along up to its arrival."""
        r = self.config.repulsion
        cfg = PotentialConfig(eta=r.eta, influence=r.influence)
        centres = torch.as_tensor(last[:, :2], dtype=torch.float32)
        walking = torch.as_tensor(last[:, 2:4], dtype=torch.float32)
        if not r.horizon or not len(last):
            term = repulsive_potential(nxt[:, :2], centres, self.obstacle_radius,
                                       self.robot.radius, cfg)
        else:
            dt = self.control_dt
            ahead = centres + dt * walking  # the obstacles one period on, where x' meets them
            if plan or r.held_action:
                if plan:
                    path, arrives = plan
                    path = path[:, :periods(r.horizon, dt) + 1]
                else:
                    path = held_positions(self.dynamics, nxt, actions, periods(r.horizon, dt))
                    arrives = None
                # only obstacles that can come within the influence matter (a bound)
                near = within_reach(path, ahead, walking, dt, cfg.influence + self.obstacle_radius
                                    + self.robot.radius)
                d = path_clearance(path, ahead[near], walking[near], dt, until=arrives)
            else:
                velocity = (nxt[:, :2] - torch.as_tensor(state[:2], dtype=torch.float32)) / dt
                d = closest_approach(nxt[:, :2], velocity, ahead, walking, r.horizon)
            term = repulsion_of_distance(d, self.obstacle_radius, self.robot.radius, cfg)
        if r.goal_fade and to_goal is not None:
            term = term * (to_goal / r.goal_fade).clamp(max=1.0)
        return term

    def arrival(self, obs: Observation, nxt: torch.Tensor, actions: torch.Tensor,
                goal: torch.Tensor, to_goal: torch.Tensor, fixed: torch.Tensor | None):
        """(arrival cost (l,) [m], the best plans' positions (l, T, 2), their arrival
        indices (l,)) of the candidates' goal-approach plans; fixed (l,): the rest of
        their cost but the repulsion (None: 0).

        The plans end at the first T from which no later period can change the chosen
        candidate: a period t > T costs at least speed x t dt, so once speed x (T + 1) dt
        exceeds some candidate's whole cost on the plans so far (arrival, fixed terms and
        repulsion: an upper bound on the least cost), every candidate whose arrival lies
        later is beaten, and those whose arrival lies earlier keep theirs and their
        repulsion. The choice (and the chosen plan) is the full-length plans' own."""
        a, dt = self.config.approach, self.control_dt
        last = obs.obstacles_world[:, -1]
        bound = {"least": -float("inf")}  # no whole-cost test before `later` passes this

        def done(positions: torch.Tensor) -> bool:
            T = positions.shape[2]
            later = a.speed * (T + 1) * dt
            if later <= bound["least"]:  # testing less often only ends the plans later
                return False
            cost, path, when = arrival(positions, goal, a.speed, dt)
            lower = cost if fixed is None else cost + fixed  # the repulsion is >= 0
            if later <= float(lower.min()):
                return False
            best = torch.topk(lower, min(EARLY_STOP_PROBES, len(lower)), largest=False).indices
            total = lower[best]
            if self.config.repulsion.eta:
                total = total + self.repulsion_term(obs.ego, nxt[best], last, to_goal[best],
                                                    actions[best], (path[best], when[best]))
            bound["least"] = float(total.min()) + 1e-6
            return later > bound["least"]

        plans = approach_plans(self.dynamics, nxt, actions, self.second_actions,
                               periods(a.hold, dt), periods(a.horizon, dt),
                               done if self.early_stop else None)
        return arrival(plans, goal, a.speed, dt)


EARLY_STOP_PROBES = 4
"""Candidates whose whole cost bounds the least cost when goal-approach plans may end."""


class ProposalNominal:
    """Keeps to a proposed action: see the module docstring.

    propose(obs) -> the robot's action (float64, inside its box)."""

    def __init__(self, robot: Robot, propose: Callable[[Observation], np.ndarray]):
        self.robot, self.propose = robot, propose
        self._proposed: np.ndarray | None = None

    def proposal(self, obs: Observation) -> np.ndarray:
        self._proposed = np.asarray(self.propose(obs), dtype=np.float64)
        return self._proposed

    def normalised(self, actions) -> np.ndarray:
        """(..., m) robot actions -> [-1, 1] per component."""
        lo, hi = self.robot.action_low, self.robot.action_high
        return 2.0 * (np.asarray(actions, dtype=np.float64) - lo) / (hi - lo) - 1.0

    def rank(self, obs: Observation, actions: torch.Tensor, adm: Admission) -> torch.Tensor:
        """Distance to the proposal (candidate 0, exactly) in normalised action space."""
        acts = np.vstack([self._proposed[None], actions[1:].double().numpy()])
        target = self.normalised(self._proposed)
        return torch.as_tensor(np.linalg.norm(self.normalised(acts) - target, axis=1),
                               dtype=torch.float64)


def planned_rows(admitted: torch.Tensor, limit: int) -> torch.Tensor:
    """Indices of the candidates that get goal-approach plans, from the (l,) admitted
    mask of candidates ordered as `sample_candidates` draws them (random ones, then the
    previous and the stop action): every admitted one when limit is 0 or not exceeded,
    else the previous and stop actions (where admitted) and the first random ones."""
    rows = torch.nonzero(admitted).flatten()
    if not limit or len(rows) <= limit:
        return rows
    fixed = rows[rows >= len(admitted) - 2]
    return torch.cat([rows[rows < len(admitted) - 2][:limit - len(fixed)], fixed])
