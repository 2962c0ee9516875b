"""The privileged planner: a floor reference, NOT a deployable method.

Every control step it snapshots the true world (`get_world_state`), simulates each plan
of a fixed library in the real MuJoCo + ORCA world over a horizon, restores the
snapshot, and applies the first action of the best plan. It therefore knows exactly how
the pedestrians will move and how the robot responds: no deployed controller can. Its
failures bound from below how many failures any controller could have avoided.

Plans: first the nominal goal-seeker run closed-loop over the horizon; when that stays
contact-free it is applied (most steps, one rollout). Otherwise a library of constant
actions on a grid over the action box (`grid` x `grid`, bounds included) is searched,
and with `lead_in` k > 0 also each library action held for k periods and then the
goal-seeker (turn away, then drive on: the way round a wall that no constant action finds):
among contact-free plans, the one ending nearest the goal (a plan that reaches the goal
first wins); with none contact-free, the one whose first contact comes latest. It never
declares a control failure and is deterministic.

The simulator is deterministic, so after the goal-seeker's action was applied the world is
exactly the last nominal rollout's first period, and that rollout's remaining periods need
no re-simulation: with `reuse_nominal` (default) only its one new last period is simulated
when the world matches that snapshot bit for bit (checked, else a fresh rollout). The
decisions are those of the plain planner (tested); most steps then cost one period.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncbf_mj.common.validation import check_int
from sncbf_mj.controllers.base import Decision, register_controller
from sncbf_mj.controllers.nominal import GoalSeekingController
from sncbf_mj.scenarios.base import MujocoScenario, Observation, WorldState, same_world_state


@dataclass(frozen=True)
class PlannerConfig:
    grid: int = 6
    """Values per action dimension: grid^2 constant-action plans."""
    horizon: int = 15
    """Control periods simulated per plan (1.5 s at 0.1 s)."""
    lead_in: int = 0
    """k > 0: the library also holds each action for k periods, then hands over to the
    goal-seeker (doubling the plans searched on conflict); 0: constant plans only."""
    reuse_nominal: bool = True
    """Extend the last step's contact-free nominal rollout by one period when the world is
    exactly its first period, instead of re-simulating it (the same decisions, cheaper)."""

    def __post_init__(self):
        check_int("PlannerConfig.grid", self.grid, low=2)
        check_int("PlannerConfig.horizon", self.horizon, low=1)
        check_int("PlannerConfig.lead_in", self.lead_in, low=0, high=self.horizon,
                  fix="a lead-in longer than the horizon is a constant plan")


def plan_library(robot, grid: int) -> np.ndarray:
    """(grid^m, m) constant actions on a grid over the action box, bounds included."""
    axes = [np.linspace(lo, hi, grid) for lo, hi in zip(robot.action_low, robot.action_high)]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))


@dataclass
class PlanOutcome:
    first_contact: int
    """Period of the first contact (or flip), horizon + 1 when none."""
    goal_step: int
    """Period at which the goal was reached, horizon + 1 when not."""
    final_distance: float
    """[m] distance to the goal at the end of the plan."""


class PrivilegedPlanner:
    """Needs the scenario itself (true simulator access), not only observations."""

    privileged = True

    def __init__(self, scenario: MujocoScenario, config: PlannerConfig = PlannerConfig()):
        self.scenario, self.config = scenario, config
        constant = plan_library(scenario.robot, config.grid)
        self.plans = constant if not config.lead_in else np.vstack([constant, constant])
        """(P, m) first actions of the library's plans."""
        self.holds = np.full(len(self.plans), config.horizon)
        """(P,) periods each plan holds its action before the goal-seeker takes over."""
        if config.lead_in:
            self.holds[len(constant):] = config.lead_in
        self.seeker = GoalSeekingController(scenario.robot)
        self.searches = 0
        """Control steps at which the nominal plan was not contact-free (library searched)."""
        self.reused = 0
        """Control steps at which the last nominal rollout was extended, not re-simulated."""
        self._nominal: list[WorldState] = []
        """Snapshots after periods 1, 2, ... of the last contact-free nominal rollout."""
        self._nominal_at_goal = False
        """Whether that rollout ended at the goal (before the horizon) rather than at it."""

    def reset(self, state: np.ndarray) -> None:
        self._nominal = []

    def simulate(self, action: np.ndarray | None, hold: int | None = None,
                 periods: int | None = None, record: list | None = None) -> PlanOutcome:
        """Run one plan from the current world (the caller restores it): `action` held
        for `hold` periods (default: the whole horizon) and then the goal-seeker, or None
        for the nominal goal-seeker closed-loop; `periods` (default the horizon) periods;
        `record`: a list that gets the world's snapshot after each period."""
        env, H = self.scenario, self.config.horizon
        hold = H if hold is None else hold
        periods = H if periods is None else periods
        obs = env.observation()
        for t in range(1, periods + 1):
            held = action is not None and t <= hold
            obs, info = env.step(action if held else self.seeker(obs.ego, obs.goal))
            if info.collision or not info.upright:
                return PlanOutcome(t, H + 1, np.inf)
            if record is not None:
                record.append(env.get_world_state())
            if info.goal_reached:
                return PlanOutcome(H + 1, t, 0.0)
        return PlanOutcome(H + 1, H + 1, float(env.robot.goal_distance(obs.ego, obs.goal)))

    def nominal_is_clear(self) -> bool:
        """Whether the nominal goal-seeker stays contact-free over the horizon from the
        current world (which is left as it was); reuses the last rollout where exact."""
        env, H = self.scenario, self.config.horizon
        snapshot = env.get_world_state()
        last, self._nominal = self._nominal, []
        if self.config.reuse_nominal and len(last) > 1 and same_world_state(snapshot, last[0]):
            known = last[1:]  # periods 1 .. len - 1 from here, contact-free
            self.reused += 1
            if self._nominal_at_goal:  # it still reaches the goal, sooner
                self._nominal = known
                return True
            env.set_world_state(known[-1])
            periods = 1  # only the new last period
        else:
            known, periods = [], None
        record: list = []
        outcome = self.simulate(None, periods=periods, record=record)
        env.set_world_state(snapshot)
        if outcome.first_contact <= H:
            return False
        self._nominal, self._nominal_at_goal = known + record, outcome.goal_step <= H
        return True

    def evaluate(self, plans=None) -> list[PlanOutcome]:
        """Each plan's outcome from the current world, which is left as it was. plans:
        a list of (first action or None for the nominal plan, hold); default the library."""
        env = self.scenario
        snapshot = env.get_world_state()
        out = []
        for a, hold in (zip(self.plans, self.holds) if plans is None else plans):
            out.append(self.simulate(a, hold))
            env.set_world_state(snapshot)
        return out

    def can_escape(self) -> bool:
        """Whether some plan (the nominal one or the library's) stays contact-free over
        the horizon from the current world."""
        return any(o.first_contact > self.config.horizon
                   for o in self.evaluate([(None, None), *zip(self.plans, self.holds)]))

    def decide(self, obs: Observation) -> Decision:
        H = self.config.horizon
        if self.nominal_is_clear():
            return Decision(self.seeker(obs.ego, obs.goal), True, 1, float("nan"))
        self.searches += 1
        outcomes = self.evaluate()
        safe = [i for i, o in enumerate(outcomes) if o.first_contact > H]
        if safe:
            best = min(safe, key=lambda i: (outcomes[i].goal_step, outcomes[i].final_distance))
        else:
            best = max(range(len(outcomes)), key=lambda i: outcomes[i].first_contact)
        return Decision(self.plans[best].copy(), True, len(safe), float("nan"))


@register_controller("privileged_planner")
def _make(scenario, *, generator, grid: int = PlannerConfig.grid,
          horizon: int = PlannerConfig.horizon,
          lead_in: int = PlannerConfig.lead_in,
          reuse_nominal: bool = PlannerConfig.reuse_nominal) -> PrivilegedPlanner:
    """The floor reference (true-simulator look-ahead; deterministic, not deployable)."""
    return PrivilegedPlanner(scenario, PlannerConfig(grid=grid, horizon=horizon, lead_in=lead_in,
                                                     reuse_nominal=reuse_nominal))
