"""The SN-CBF sampling controller (paper Sec. VI).

Every control step:
  1. candidates: l actions, uniform over the action box, always including the previous
     action and the stop action;
  2. the learned dynamics predict each candidate's next state x'_i (one batch);
  3. the aggregated barrier prod_j max(min(B(x'_i, h_j), b) / b, 0) over obstacles
     within the barrier's training sensing radius scores every (candidate, obstacle)
     pair in one pass (`controllers.base.score_candidates`); b is the γ the barrier was
     trained with, read from its checkpoint;
  4. feasible candidates have aggregated B > 0; the one whose predicted position is
     nearest the goal is applied. With none feasible the robot brakes (stop action) and
     the step is a control failure. That is the paper's rule (`rule="paper"`).

Two stricter rules ask more of the candidates first, and fall back to the paper's test
when no candidate meets them (so they never declare more control failures):
  "margin"  B_agg(x') >= margin;
  "cbf"     the discrete-time CBF condition B_agg(x') >= (1 - alpha) B_agg(x), with
            B_agg(x) the current state's value against the same histories.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
import torch

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.controllers.base import (Decision, aggregated_barrier, least_barrier,
                                       register_controller,
                                       resolve_barrier, resolve_dynamics, sample_candidates,
                                       scenario_control_dt, score_candidates, to_action,
                                       uniform_actions)
from sncbf_mj.controllers.anticipation import (approach_plans, arrival, held_positions,
                                               path_clearance, second_actions, within_reach)
from sncbf_mj.controllers.route_field import RouteField, RouteFieldConfig
from sncbf_mj.controllers.potential import (PotentialConfig, closest_approach,
                                            repulsion as repulsive_potential,
                                            repulsion_of_distance)
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation


RULES = ("paper", "margin", "cbf")
WHEN_INFEASIBLE = ("fail", "brake", "escape")


@dataclass(frozen=True)
class SNCBFControllerConfig:
    candidates: int = 128
    """l: actions scored per step, previous and stop action included."""
    rule: str = "paper"
    """Feasibility test: "paper" (B_agg(x') > 0), "margin" or "cbf" (see the module
    docstring), the last two falling back to "paper" when nothing passes them."""
    margin: float = 0.3
    """rule "margin": the aggregated barrier a preferred candidate must reach."""
    alpha: float = 0.3
    """rule "cbf": B_agg(x') >= (1 - alpha) B_agg(x)."""
    goal_lookahead: float = 0.0
    """Control periods m by which the progress test extrapolates each candidate's step:
    candidates are ranked by the goal distance of x' + m (x' - x) (0: of x', the
    paper's rule). A robot that commands acceleration (the double integrator) moves
    almost the same distance in one period whatever it does, so with m = 0 the nearest-
    goal rule just keeps speeding up toward the goal."""
    goal_approach_radius: float = 0.0
    """[m] within this distance of the goal the candidates are ranked by their arrival cost
    instead of the goal distance of x' (`controllers.anticipation`): each candidate is
    held for `goal_approach_hold` periods, then each of nine second actions (or the same
    one) to `goal_approach_periods`, through the learned dynamics; the cost is the best
    plan's min over periods t of (goal distance at t + goal_approach_speed x t dt), the
    soonest close approach. The repulsion term then looks along that plan up to its
    arrival. A car whose goal lies inside its turning circle otherwise circles or rocks
    beside it: no single held arc comes closer, a back-out-then-turn plan does.
    0: off (the paper's one-step test)."""
    goal_approach_hold: int = 5
    """Periods each candidate's action is held for by the arrival cost's plans."""
    goal_approach_periods: int = 25
    """Periods of the arrival cost's plans (the candidate held, then a second action)."""
    goal_approach_speed: float = 0.5
    """[m/s] the arrival cost's price of time: reaching the goal t seconds later must come
    this much closer per second to be preferred."""
    goal_approach_candidates: int = 0
    """At most this many feasible candidates get plans, and only they can be chosen within
    the approach radius: the previous and the stop action (when feasible), then random
    ones in the order drawn (a uniform subset). 0: every feasible candidate. The plans
    cost (K + 1) x periods learned-dynamics predictions per candidate."""
    when_infeasible: str = "fail"
    """With no feasible candidate: "fail" (the paper: brake and declare a control
    failure, which ends an evaluation episode), "brake" (apply the stop action and go
    on; only a collision then fails the episode) or "escape" (apply the candidate whose
    smallest unclipped B_j(x') is largest, and go on)."""
    viability_horizon: int = 0
    """H [control periods]: prefer candidates with a predicted way out. From each
    candidate's x', one of `viability_actions` constant actions (the stop action among
    them) held for H more periods must keep B_agg > 0 at every period, the obstacles'
    histories extrapolated at their last observed velocity (learned dynamics only; how
    the obstacles really move stays unknown). Candidates that pass are preferred before
    the rule's own preference; with none, the rule decides alone (0: off, the paper)."""
    viability_actions: int = 8
    """Constant continuation actions tried per candidate by the viability test."""
    aggregation_clip: float = 0.0
    """b of the aggregation prod_j max(min(B_j, b)/b, 0) (0: the gamma the barrier was
    trained with, the paper's). A larger b grades the aggregate over more of the safe set."""
    safety_weight: float = 0.0
    """[m] ranking among the feasible candidates: goal distance + safety_weight (1 - B_agg(x')),
    trading progress for keeping the aggregated barrier high (0: the paper's nearest goal)."""
    repulsion: float = 0.0
    """[m^3] eta of a potential-field term added to that ranking: repulsion * sum_j
    (1/d_j - 1/influence)^2 over obstacles within `controllers.potential`'s influence,
    d_j the predicted clearance to obstacle j's current disc (S-PFM's term; the barrier
    still decides feasibility). 0: off, the paper."""
    repulsion_horizon: float = 0.0
    """[s] T of the repulsion term: with T > 0, d_j is the clearance at the closest approach
    within T s, the candidate moving on at its predicted velocity (x' - x) / dt and obstacle
    j at its last observed velocity (constant-velocity anticipation, as S-MPC predicts
    obstacles); 0: the clearance at x' (S-PFM's term)."""
    repulsion_held_action: bool = False
    """With repulsion_horizon T > 0: the candidate moves on by holding its action for the
    T / dt periods after x' through the learned dynamics, instead of at its predicted
    velocity (x' - x) / dt; the closest approach is taken period by period (segment by
    segment) against the obstacles at their last observed velocities. A car's one-step
    velocity barely depends on the action; its held action does (a turn, a brake)."""
    repulsion_influence: float = PotentialConfig.influence
    """[m] clearance beyond which the repulsion term is 0 (S-PFM's influence by default)."""
    repulsion_goal_fade: float = 0.0
    """[m] within this goal distance the repulsion term is scaled by goal distance / fade,
    so that it vanishes at the goal (Ge and Cui's remedy for a goal that a nearby obstacle
    makes unreachable). 0: off."""

    route_resolution: float = 0.0
    """[m] cell size of a global route field (`controllers.route_field`): each step a
    cost-to-go grid around the sensed obstacles (current and predicted discs), whose
    excess over the free-space distance is added to each candidate's goal distance, so
    that the ranking prefers a way round a jammed crowd. 0: off (the paper's ranking)."""
    route_margin: float = RouteFieldConfig.margin
    """[m] the route field's grid covers the robot, the goal and this much around them."""
    route_crowd_cost: float = RouteFieldConfig.crowd_cost
    """Extra price per metre inside an obstacle's contact disc in the route field."""
    route_inflation: float = RouteFieldConfig.inflation
    """[m] the route field's price falls to 0 over this distance beyond the contact disc."""
    route_lookahead: float = RouteFieldConfig.lookahead
    """[s] the route field also prices each obstacle where constant velocity puts it up
    to this far ahead (every 0.5 s)."""

    def route_config(self) -> RouteFieldConfig:
        return RouteFieldConfig(resolution=self.route_resolution, margin=self.route_margin,
                                crowd_cost=self.route_crowd_cost, inflation=self.route_inflation,
                                lookahead=self.route_lookahead)

    def __post_init__(self):
        if self.route_resolution:
            self.route_config()  # validates the route field's settings
        if self.candidates < 3:
            raise ValueError(f"candidates must be >= 3 (random ones + previous + stop), "
                             f"got {self.candidates}")
        if self.rule not in RULES:
            raise ValueError(f"rule must be one of {RULES}, got {self.rule!r}")
        if self.when_infeasible not in WHEN_INFEASIBLE:
            raise ValueError(f"when_infeasible must be one of {WHEN_INFEASIBLE}, got "
                             f"{self.when_infeasible!r}")
        check_real("SNCBFControllerConfig.margin", self.margin, low=0.0, high=1.0)
        check_real("SNCBFControllerConfig.alpha", self.alpha, low=0.0, high=1.0)
        check_real("SNCBFControllerConfig.goal_approach_radius", self.goal_approach_radius, low=0.0)
        check_int("SNCBFControllerConfig.goal_approach_hold", self.goal_approach_hold, low=1)
        check_int("SNCBFControllerConfig.goal_approach_periods", self.goal_approach_periods,
                  low=self.goal_approach_hold, fix="at least goal_approach_hold")
        check_real("SNCBFControllerConfig.goal_approach_speed", self.goal_approach_speed, low=0.0)
        check_int("SNCBFControllerConfig.goal_approach_candidates", self.goal_approach_candidates,
                  low=0, fix="0 (every feasible candidate) or a positive count")
        check_int("SNCBFControllerConfig.viability_horizon", self.viability_horizon, low=0)
        check_int("SNCBFControllerConfig.viability_actions", self.viability_actions, low=1)
        check_real("SNCBFControllerConfig.aggregation_clip", self.aggregation_clip, low=0.0)
        check_real("SNCBFControllerConfig.safety_weight", self.safety_weight, low=0.0)
        check_real("SNCBFControllerConfig.repulsion", self.repulsion, low=0.0)
        check_real("SNCBFControllerConfig.repulsion_horizon", self.repulsion_horizon, low=0.0)
        check_real("SNCBFControllerConfig.repulsion_influence", self.repulsion_influence,
                   low=0.0, low_open=True)
        check_real("SNCBFControllerConfig.repulsion_goal_fade", self.repulsion_goal_fade, low=0.0)
        if self.repulsion_held_action and not self.repulsion_horizon:
            raise ValueError("SNCBFControllerConfig.repulsion_held_action needs repulsion_horizon "
                             "> 0 (--repulsion-horizon): it says how long the action is held")
        if self.repulsion_horizon and not self.repulsion:
            raise ValueError("SNCBFControllerConfig.repulsion_horizon > 0 needs repulsion > 0 "
                             "(--repulsion): the horizon only shapes the repulsion term")


BRAKE_RULE = SNCBFControllerConfig(rule="margin", margin=0.5, when_infeasible="brake")
"""The previous deployed rule (margin 0.5, brake when nothing is feasible), chosen on the
hardware twin's seeds 0-4 in session 4. SN-CBF+PPO and the training-progress test were
measured with it and keep it until they are re-measured."""
DEPLOYED_RULE = dataclasses.replace(BRAKE_RULE, when_infeasible="escape", safety_weight=2.0)
"""The deployed rule: margin 0.5, ranking by goal distance + 2 m x (1 - B_agg), and the
least unsafe candidate instead of braking when nothing is feasible. Chosen on the
hardware twin's seeds 0-4, CrowdNav's validation cases and the density study's seeds 0-4
(docs/results.md); the base of the later rules, still used by experiments.baselines and
on-policy training (`rule_settings`). `SNCBFControllerConfig()` itself is the paper's rule."""


REPULSION_RULE = dataclasses.replace(DEPLOYED_RULE, repulsion=0.05, repulsion_horizon=1.0,
                                     repulsion_influence=0.5, repulsion_goal_fade=2.0)
"""DEPLOYED_RULE plus an anticipating repulsion in the ranking (eta 0.05 m^3 at the
closest approach within 1 s, the candidate at its one-step velocity and the obstacles at
theirs, zero beyond 0.5 m clearance, fading within 2 m of the goal): the twin's rule of
session 10, chosen on its seeds 0-4 with three ensembles (docs/results.md); the base of
CROWDNAV_RULE."""


TWIN_RULE = dataclasses.replace(REPULSION_RULE, repulsion_held_action=True,
                                goal_approach_radius=1.5)
"""The hardware twin's rule: REPULSION_RULE with the repulsion taken along each candidate
held for the 1 s horizon through the learned dynamics, and, within 1.5 m of the goal,
candidates ranked by the soonest close approach of their two-segment plans
(`controllers.anticipation`). Chosen on the twin's seeds 0-4 (docs/results.md, session 11:
28 failures of 250 under REPULSION_RULE, 15 under this one). The density study deploys it
too (experiments.density_study.STUDY_RULE: its seeds 0-4, 71 failures of 600 against 125
under DEPLOYED_RULE, session 14)."""


CROWDNAV_RULE = dataclasses.replace(REPULSION_RULE, repulsion_horizon=3.0, goal_approach_radius=1.5,
                                    route_resolution=0.15, route_margin=6.0)
"""CrowdNav's rule: REPULSION_RULE looking 3 s ahead (12 of CrowdNav's 0.25 s periods),
within 1.5 m of the goal the twin's goal-approach plans, and a route field (0.15 m cells,
6 m around the robot and the goal; `controllers.route_field`) adding the detour round the
crowd to each candidate's goal distance. Chosen on CrowdNav's validation cases (seeds
0-99, the three barrier draws): horizon 1 / 2 / 3 s gave success 0.90 / 0.97 / 0.99 on
average at 5 humans, against 0.82 without the term (session 10); the approach plans,
0.79 against 0.72 at 20 humans (session 13); the route field, 0.91 against 0.79 at 20
humans and 0.98 against 0.94 at 10 (session 15; docs/results.md)."""


def rule_settings(config: SNCBFControllerConfig) -> dict:
    """The rule's fields of `config` as "sncbf" controller settings (ControllerSpec). The
    fields added in session 11 appear only where they differ from the default, so that the
    job hashes of runs stored before them (evaluation.sweep) stay valid."""
    settings = {name: getattr(config, name) for name in
                ("rule", "margin", "alpha", "when_infeasible", "safety_weight", "repulsion",
                 "repulsion_horizon", "repulsion_influence", "repulsion_goal_fade")}
    default = SNCBFControllerConfig()
    settings.update({name: getattr(config, name) for name in LATER_RULE_FIELDS
                     if getattr(config, name) != getattr(default, name)})
    return settings


LATER_RULE_FIELDS = ("repulsion_held_action", "goal_approach_radius", "goal_approach_hold",
                     "goal_approach_periods", "goal_approach_speed", "goal_approach_candidates",
                     "route_resolution", "route_margin", "route_crowd_cost", "route_inflation",
                     "route_lookahead")


DEPLOYED_GOAL_LOOKAHEAD = {"double_integrator": 10.0}
"""goal_lookahead [control periods] deployed per robot where it is not 0: chosen on the
density study's seeds 0-4 at 6 and 60 pedestrians (docs/results.md); the car and the
Dubins robot showed no difference, so they keep the paper's one-step rule."""


class SNCBFController:
    def __init__(self, robot: Robot, dynamics: DynamicsModel, barrier,
                 config: SNCBFControllerConfig = SNCBFControllerConfig(),
                 generator: torch.Generator | None = None, control_dt: float | None = None,
                 obstacle_radius: float = 0.3):
        """barrier: an SNCBF or SNCBFEnsemble; its `trained_with` gives b and the radius.
        control_dt [s]: the period between history entries (needed by the viability test).
        obstacle_radius [m]: the obstacles' disc radius (used by the repulsion term)."""
        for name in ("repulsion_horizon", "viability_horizon", "goal_approach_radius"):
            if getattr(config, name) and control_dt is None:
                raise ValueError(f"SNCBFControllerConfig.{name} > 0 needs the control period: "
                                 "pass control_dt (the scenario's config.control_dt)")
        self.robot, self.dynamics, self.barrier, self.config = robot, dynamics, barrier, config
        self.control_dt, self.obstacle_radius = control_dt, obstacle_radius
        self.b_clip = config.aggregation_clip or barrier.trained_with.gamma
        self.sensing_radius = barrier.trained_with.sensing_radius
        self.gen = generator if generator is not None else torch.Generator().manual_seed(0)
        self.previous = np.asarray(robot.stop_action(np.zeros(robot.state_dim)), dtype=float)
        self.second_actions = second_actions(robot) if config.goal_approach_radius else None
        self.route = RouteField(config.route_config()) if config.route_resolution else None

    def reset(self, state: np.ndarray) -> None:
        self.previous = self.robot.stop_action(state)

    def candidates(self, state: np.ndarray) -> torch.Tensor:
        return sample_candidates(self.robot, self.config.candidates, self.previous, state, self.gen)

    def scores(self, state: np.ndarray, histories: np.ndarray, actions: torch.Tensor):
        """(next states (l, n), aggregated barrier (l,)) for candidate actions."""
        return score_candidates(self.dynamics, self.barrier, state, histories, actions,
                                self.sensing_radius, self.b_clip)

    def preferred(self, state: np.ndarray, histories: np.ndarray, agg: torch.Tensor) -> torch.Tensor:
        """(l,) bool: the candidates the rule prefers (all feasible ones for "paper")."""
        cfg = self.config
        if cfg.rule == "margin":
            return agg >= cfg.margin
        if cfg.rule == "cbf":
            now = self.current_value(state, histories)
            return agg >= (1.0 - cfg.alpha) * now
        return agg > 0

    @torch.no_grad()
    def viable(self, state: np.ndarray, histories: np.ndarray, nxt: torch.Tensor) -> torch.Tensor:
        """(l,) bool: candidates (predicted next states nxt (l, n)) from which some constant
        continuation keeps B_agg > 0 for `viability_horizon` periods, the histories
        (N, k, 4) extrapolated at constant velocity (see SNCBFControllerConfig)."""
        cfg, robot = self.config, self.robot
        L, n = nxt.shape
        K = cfg.viability_actions
        stop = torch.as_tensor(robot.stop_action(state), dtype=torch.float32)[None]
        cont = torch.cat([uniform_actions(robot, (K - 1,), self.gen), stop])  # (K, m)
        x = nxt[:, None].expand(L, K, n).reshape(L * K, n)
        a = cont[None].expand(L, K, cont.shape[1]).reshape(L * K, -1)
        h = np.array(histories, dtype=np.float64)
        ok = torch.ones(L * K, dtype=torch.bool)
        for _ in range(cfg.viability_horizon):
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

    def decide(self, obs: Observation) -> Decision:
        return self.decide_with(obs)

    def decide_with(self, obs: Observation, extra_action: np.ndarray | None = None,
                    cost=None) -> Decision:
        """One step; extra_action (action_dim,) joins the candidates, and cost
        ((l, m) float64 actions -> (l,) costs) replaces the nearest-goal ranking."""
        state = obs.ego
        actions = self.candidates(state)
        if extra_action is not None:
            extra = torch.as_tensor(np.asarray(extra_action), dtype=torch.float32)[None]
            actions = torch.cat([extra, actions[1:]])  # in place of one random candidate
        nxt, agg = self.scores(state, obs.obstacles_world, actions)
        feasible = agg > 0
        viable = (self.viable(state, obs.obstacles_world, nxt) & feasible
                  if self.config.viability_horizon and feasible.any() else None)
        preferred = (self.preferred(state, obs.obstacles_world, agg) & feasible
                     if self.config.rule != "paper" else None)
        # the first non-empty of: preferred and viable, viable, preferred, feasible
        tiers = ([preferred & viable] if viable is not None and preferred is not None else [])
        tiers += [m for m in (viable, preferred) if m is not None]
        feasible = next((m for m in tiers if m.any()), feasible)
        if not feasible.any():
            if self.config.when_infeasible == "escape":  # the least unsafe candidate
                least = least_barrier(self.barrier, nxt, state, obs.obstacles_world,
                                      self.sensing_radius)
                action = to_action(self.robot, actions[int(torch.argmax(least))])
            else:
                action = self.robot.stop_action(state)
            self.previous = action
            return Decision(action, self.config.when_infeasible != "fail", 0, 0.0)
        if cost is not None:
            if extra_action is not None:  # exactly the given action, not its float32 copy
                acts = np.vstack([np.asarray(extra_action, dtype=np.float64)[None],
                                  actions[1:].double().numpy()])
            else:
                acts = actions.double().numpy()
            rank = torch.as_tensor(cost(acts), dtype=torch.float64)
        else:
            aim = nxt[:, :2]
            if self.config.goal_lookahead:
                step = nxt[:, :2] - torch.as_tensor(state[:2], dtype=torch.float32)
                aim = aim + self.config.goal_lookahead * step
            goal = torch.as_tensor(obs.goal, dtype=torch.float32)
            to_goal = torch.linalg.norm(aim - goal, dim=1)
            c = self.config
            if c.goal_approach_radius and np.linalg.norm(state[:2] - obs.goal) < c.goal_approach_radius:
                # only the planned candidates (goal_approach_candidates) can be chosen
                rows = planned_rows(feasible, c.goal_approach_candidates)
                cost, *plan = self.arrival(nxt[rows], actions[rows], goal)
            else:
                rows, cost, plan = slice(None), to_goal, None
                if self.route is not None:
                    last = obs.obstacles_world[:, -1]
                    self.route.build(state[:2], obs.goal, last[:, :2], last[:, 2:4],
                                     self.obstacle_radius + self.robot.radius)
                    cost = cost + self.route.excess(nxt[:, :2])
            if c.safety_weight:
                cost = cost + c.safety_weight * (1.0 - agg[rows])
            if c.repulsion:
                cost = cost + self.repulsion_term(state, nxt[rows], obs.obstacles_world[:, -1],
                                                  to_goal[rows], actions[rows], plan)
            rank = torch.full_like(to_goal, torch.inf)
            rank[rows] = cost
        rank[~feasible] = torch.inf
        i = int(torch.argmin(rank))
        action = (np.asarray(extra_action, dtype=np.float64).copy()
                  if i == 0 and extra_action is not None else to_action(self.robot, actions[i]))
        self.previous = action
        return Decision(action, True, int(feasible.sum()), float(agg[i]))

    def repulsion_term(self, state: np.ndarray, nxt: torch.Tensor, last: np.ndarray,
                       to_goal: torch.Tensor | None = None,
                       actions: torch.Tensor | None = None, plan=None) -> torch.Tensor:
        """The ranking's repulsion term for predicted next states nxt (l, n) against the
        obstacles' last observed (P, 4) states (x, y, vx, vy); returns (l,). to_goal (l,)
        [m]: the candidates' goal distances, for repulsion_goal_fade; actions (l, m): the
        candidates, for repulsion_held_action; plan: (positions (l, H, 2), arrival index
        (l,)) of each candidate's goal-approach plan, looked along up to its arrival and
        the repulsion horizon instead."""
        c = self.config
        cfg = PotentialConfig(eta=c.repulsion, influence=c.repulsion_influence)
        centres = torch.as_tensor(last[:, :2], dtype=torch.float32)
        walking = torch.as_tensor(last[:, 2:4], dtype=torch.float32)
        if not c.repulsion_horizon or not len(last):
            term = repulsive_potential(nxt[:, :2], centres, self.obstacle_radius,
                                       self.robot.radius, cfg)
        else:
            dt = self.control_dt
            periods = max(1, int(round(c.repulsion_horizon / dt)))
            # from the obstacles one period on, where x' meets them
            ahead = centres + dt * walking
            if plan or c.repulsion_held_action:
                if plan:
                    path, arrives = plan
                    path = path[:, :periods + 1]
                else:
                    if actions is None:
                        raise ValueError("repulsion_held_action needs the candidates' actions")
                    path, arrives = held_positions(self.dynamics, nxt, actions, periods), None
                # only obstacles that can come within the influence matter (a bound)
                near = within_reach(path, ahead, walking, dt, cfg.influence + self.obstacle_radius
                                    + self.robot.radius)
                d = path_clearance(path, ahead[near], walking[near], dt, until=arrives)
            else:
                velocity = (nxt[:, :2] - torch.as_tensor(state[:2], dtype=torch.float32)) / dt
                d = closest_approach(nxt[:, :2], velocity, ahead, walking, c.repulsion_horizon)
            term = repulsion_of_distance(d, self.obstacle_radius, self.robot.radius, cfg)
        if c.repulsion_goal_fade and to_goal is not None:
            term = term * (to_goal / c.repulsion_goal_fade).clamp(max=1.0)
        return term

    def arrival(self, nxt: torch.Tensor, actions: torch.Tensor, goal: torch.Tensor):
        """(arrival cost (l,) [m], the best plans' positions (l, H, 2), their arrival
        indices (l,)) of the candidates' goal-approach plans (see goal_approach_radius)."""
        c = self.config
        plans = approach_plans(self.dynamics, nxt, actions, self.second_actions,
                               c.goal_approach_hold, c.goal_approach_periods)
        return arrival(plans, goal, c.goal_approach_speed, self.control_dt)


@register_controller("sncbf")
def _make(scenario, *, generator, dynamics="", barrier="", candidates: int = 128,
          rule: str = SNCBFControllerConfig.rule, margin: float = SNCBFControllerConfig.margin,
          alpha: float = SNCBFControllerConfig.alpha,
          when_infeasible: str = SNCBFControllerConfig.when_infeasible,
          goal_lookahead: float = SNCBFControllerConfig.goal_lookahead,
          goal_approach_radius: float = SNCBFControllerConfig.goal_approach_radius,
          goal_approach_hold: int = SNCBFControllerConfig.goal_approach_hold,
          goal_approach_periods: int = SNCBFControllerConfig.goal_approach_periods,
          goal_approach_speed: float = SNCBFControllerConfig.goal_approach_speed,
          goal_approach_candidates: int = SNCBFControllerConfig.goal_approach_candidates,
          viability_horizon: int = SNCBFControllerConfig.viability_horizon,
          viability_actions: int = SNCBFControllerConfig.viability_actions,
          safety_weight: float = SNCBFControllerConfig.safety_weight,
          aggregation_clip: float = SNCBFControllerConfig.aggregation_clip,
          repulsion: float = SNCBFControllerConfig.repulsion,
          repulsion_horizon: float = SNCBFControllerConfig.repulsion_horizon,
          repulsion_held_action: bool = SNCBFControllerConfig.repulsion_held_action,
          repulsion_influence: float = SNCBFControllerConfig.repulsion_influence,
          repulsion_goal_fade: float = SNCBFControllerConfig.repulsion_goal_fade,
          route_resolution: float = SNCBFControllerConfig.route_resolution,
          route_margin: float = SNCBFControllerConfig.route_margin,
          route_crowd_cost: float = SNCBFControllerConfig.route_crowd_cost,
          route_inflation: float = SNCBFControllerConfig.route_inflation,
          route_lookahead: float = SNCBFControllerConfig.route_lookahead) -> SNCBFController:
    """SN-CBF: dynamics and barrier are checkpoint paths (barrier: comma-separated for an
    ensemble) or loaded models; the scenario's history length must match the barrier's."""
    robot = scenario.robot
    k = scenario.config.history_len if hasattr(scenario, "config") else None
    return SNCBFController(robot, resolve_dynamics(dynamics, robot, scenario_control_dt(scenario)),
                           resolve_barrier(barrier, robot, history_len=k),
                           SNCBFControllerConfig(
                               candidates=candidates, rule=rule, margin=margin, alpha=alpha,
                               goal_lookahead=goal_lookahead, when_infeasible=when_infeasible,
                               goal_approach_radius=goal_approach_radius,
                               goal_approach_hold=goal_approach_hold,
                               goal_approach_periods=goal_approach_periods,
                               goal_approach_speed=goal_approach_speed,
                               goal_approach_candidates=goal_approach_candidates,
                               viability_horizon=viability_horizon,
                               viability_actions=viability_actions,
                               aggregation_clip=aggregation_clip, safety_weight=safety_weight,
                               repulsion=repulsion, repulsion_horizon=repulsion_horizon,
                               repulsion_held_action=repulsion_held_action,
                               repulsion_influence=repulsion_influence,
                               repulsion_goal_fade=repulsion_goal_fade,
                               route_resolution=route_resolution, route_margin=route_margin,
                               route_crowd_cost=route_crowd_cost, route_inflation=route_inflation,
                               route_lookahead=route_lookahead),
                           generator, control_dt=scenario_control_dt(scenario),
                           obstacle_radius=scenario.obstacle_radius())


def planned_rows(feasible: torch.Tensor, limit: int) -> torch.Tensor:
    """Indices of the candidates that get goal-approach plans, from the (l,) feasibility
    mask of candidates ordered as `sample_candidates` draws them (random ones, then the
    previous and the stop action): every feasible one when limit is 0 or not exceeded,
    else the previous and stop actions (where feasible) and the first random ones."""
    rows = torch.nonzero(feasible).flatten()
    if not limit or len(rows) <= limit:
        return rows
    fixed = rows[rows >= len(feasible) - 2]
    return torch.cat([rows[rows < len(feasible) - 2][:limit - len(fixed)], fixed])


def extrapolate(histories: np.ndarray, dt: float) -> np.ndarray:
    """(N, k, 4) histories one period on: each drops its oldest entry and gains one at its
    last position + last velocity * dt, with that velocity."""
    last = histories[:, -1:].copy()
    last[..., :2] += dt * last[..., 2:]
    return np.concatenate([histories[:, 1:], last], axis=1)
