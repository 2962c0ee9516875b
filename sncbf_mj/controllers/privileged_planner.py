"""The privileged planner: a floor reference, NOT a deployable method.

Every control step it snapshots the true world (`get_world_state`), simulates each plan
of a fixed library in the real MuJoCo + ORCA world over a horizon, restores the
snapshot, and applies the first action of the best plan. It therefore knows exactly how
the pedestrians will move and how the robot responds: no deployed controller can. Its
failures bound from below how many failures any controller could have avoided.

Plans: constant actions on a grid over the action box (`grid` x `grid`, bounds
included). Best plan: among contact-free plans, the one ending nearest the goal (a plan
that reaches the goal first wins); with none contact-free, the one whose first contact
comes latest. It never declares a control failure and is deterministic.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncbf_mj.common.validation import check_int
from sncbf_mj.controllers.base import Decision, register_controller
from sncbf_mj.scenarios.base import MujocoScenario, Observation


@dataclass(frozen=True)
class PlannerConfig:
    grid: int = 6
    """Values per action dimension: grid^2 constant-action plans."""
    horizon: int = 15
    """Control periods simulated per plan (1.5 s at 0.1 s)."""

    def __post_init__(self):
        check_int("PlannerConfig.grid", self.grid, low=2)
        check_int("PlannerConfig.horizon", self.horizon, low=1)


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
        self.plans = plan_library(scenario.robot, config.grid)

    def reset(self, state: np.ndarray) -> None:
        pass

    def simulate(self, action: np.ndarray) -> PlanOutcome:
        """Run one constant-action plan from the current world (the caller restores it)."""
        env, H = self.scenario, self.config.horizon
        for t in range(1, H + 1):
            obs, info = env.step(action)
            if info.collision or not info.upright:
                return PlanOutcome(t, H + 1, np.inf)
            if info.goal_reached:
                return PlanOutcome(H + 1, t, 0.0)
        return PlanOutcome(H + 1, H + 1, float(env.robot.goal_distance(obs.ego, obs.goal)))

    def evaluate(self) -> list[PlanOutcome]:
        """Every plan's outcome from the current world, which is left as it was."""
        env = self.scenario
        snapshot = env.get_world_state()
        out = []
        for a in self.plans:
            out.append(self.simulate(a))
            env.set_world_state(snapshot)
        return out

    def can_escape(self) -> bool:
        """Whether some plan stays contact-free over the horizon from the current world."""
        return any(o.first_contact > self.config.horizon for o in self.evaluate())

    def decide(self, obs: Observation) -> Decision:
        outcomes = self.evaluate()
        H = self.config.horizon
        safe = [i for i, o in enumerate(outcomes) if o.first_contact > H]
        if safe:
            best = min(safe, key=lambda i: (outcomes[i].goal_step, outcomes[i].final_distance))
        else:
            best = max(range(len(outcomes)), key=lambda i: outcomes[i].first_contact)
        return Decision(self.plans[best].copy(), True, len(safe), float("nan"))


@register_controller("privileged_planner")
def _make(scenario, *, generator, grid: int = PlannerConfig.grid,
          horizon: int = PlannerConfig.horizon) -> PrivilegedPlanner:
    """The floor reference (true-simulator look-ahead; deterministic, not deployable)."""
    return PrivilegedPlanner(scenario, PlannerConfig(grid=grid, horizon=horizon))
