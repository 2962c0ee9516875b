"""The SN-CBF sampling controller (paper Sec. VI): a barrier filter and a nominal, composed.

Every control step:
  1. candidates: l actions, uniform over the action box, always including the previous
     action and the stop action (and, with a proposing nominal, its proposal);
  2. the barrier filter (`controllers.barrier_filter`) predicts each candidate's next
     state x' with the learned dynamics, scores it with the aggregated barrier and
     admits the candidates its tier allows (or acts its fallback when none is feasible);
  3. the nominal (`controllers.planner`) ranks the admitted candidates and the one of
     least cost is applied.

`SNCBFConfig()` is the paper's controller: admitted iff B_agg(x') > 0, the nearest goal,
a control failure when nothing is feasible. Named compositions (the deployed one, the
ablations) are in `controllers.compositions`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from sncbf_mj.common.validation import check_int
from sncbf_mj.controllers.barrier_filter import BarrierFilter, FilterConfig
from sncbf_mj.controllers.base import (Decision, register_controller, resolve_barrier,
                                       resolve_dynamics, sample_candidates,
                                       scenario_control_dt, to_action)
from sncbf_mj.controllers.planner import CostPlanner, PlannerConfig, ProposalNominal
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation


@dataclass(frozen=True)
class SNCBFConfig:
    candidates: int = 128
    """l: actions sampled per step, previous and stop action included."""
    filter: FilterConfig = field(default_factory=FilterConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    """The cost planner that ranks admitted candidates (unused when a proposing nominal,
    e.g. the goal-seeker or PPO, is given)."""

    def __post_init__(self):
        check_int("SNCBFConfig.candidates", self.candidates, low=3,
                  fix="random ones + previous + stop")


class SNCBFController:
    def __init__(self, robot: Robot, dynamics: DynamicsModel, barrier,
                 config: SNCBFConfig = SNCBFConfig(),
                 generator: torch.Generator | None = None, control_dt: float | None = None,
                 obstacle_radius: float = 0.3, nominal=None):
        """barrier: an SNCBF or SNCBFEnsemble (None with the filter off). control_dt [s]:
        the control period (needed by every horizon). obstacle_radius [m]: the obstacles'
        disc radius (used by the planner's repulsion and route field). nominal: a
        `ProposalNominal` instead of the config's cost planner."""
        self.robot, self.dynamics, self.config = robot, dynamics, config
        self.filter = BarrierFilter(robot, dynamics, barrier, config.filter, control_dt)
        self.nominal = nominal if nominal is not None else CostPlanner(
            robot, dynamics, config.planner, control_dt, obstacle_radius)
        self.gen = generator if generator is not None else torch.Generator().manual_seed(0)
        self.previous = np.asarray(robot.stop_action(np.zeros(robot.state_dim)), dtype=float)

    @property
    def barrier(self):
        """The learned barrier the filter scores with (None with the filter off)."""
        return self.filter.barrier

    @barrier.setter
    def barrier(self, value) -> None:
        self.filter.barrier = value

    @property
    def sensing_radius(self) -> float:
        """[m] the barrier's training sensing radius: obstacles beyond it are not scored."""
        return self.filter.sensing_radius

    @sensing_radius.setter
    def sensing_radius(self, value: float) -> None:
        self.filter.sensing_radius = value

    def reset(self, state: np.ndarray) -> None:
        self.previous = self.robot.stop_action(state)

    def candidates(self, state: np.ndarray) -> torch.Tensor:
        return sample_candidates(self.robot, self.config.candidates, self.previous, state, self.gen)

    def decide(self, obs: Observation) -> Decision:
        proposal = self.nominal.proposal(obs) if self.nominal.proposal is not None else None
        actions = self.candidates(obs.ego)
        if proposal is not None:  # in place of one random candidate
            actions = torch.cat([torch.as_tensor(proposal, dtype=torch.float32)[None], actions[1:]])
        adm = self.filter.admit(obs, actions, self.gen)
        kept = bool((adm.barrier > 0).any()) if self.filter.config.enabled else None
        if adm.fallback is not None:
            self.previous = adm.fallback
            return Decision(adm.fallback, not adm.failed, 0, 0.0, kept)
        rank = self.nominal.rank(obs, actions, adm)
        rank[~adm.admitted] = torch.inf
        i = int(torch.argmin(rank))
        action = (proposal.copy() if i == 0 and proposal is not None
                  else to_action(self.robot, actions[i]))
        self.previous = action
        return Decision(action, True, int(adm.admitted.sum()), float(adm.barrier[i]), kept)


def build_sncbf(scenario, generator, dynamics, barrier, config: SNCBFConfig,
                nominal=None) -> SNCBFController:
    """An SNCBFController for `scenario` (its robot, control period and obstacle radius);
    dynamics and barrier are checkpoint paths (barrier: comma-separated for an ensemble)
    or loaded models; the barrier is not loaded when the filter is off."""
    robot = scenario.robot
    dt = scenario_control_dt(scenario)
    k = scenario.config.history_len if hasattr(scenario, "config") else None
    loaded = resolve_barrier(barrier, robot, history_len=k) if (config.filter.enabled or barrier) else None
    return SNCBFController(robot, resolve_dynamics(dynamics, robot, dt), loaded, config, generator,
                           control_dt=dt, obstacle_radius=scenario.obstacle_radius(),
                           nominal=nominal)


@register_controller("sncbf")
def _make(scenario, *, generator, dynamics="", barrier="", config: SNCBFConfig | str = "paper",
          nominal: str = "planner") -> SNCBFController:
    """SN-CBF: `config` an SNCBFConfig or the name of a composition
    (controllers.compositions.COMPOSITIONS); `nominal` "planner" (the config's cost
    planner) or "goal_seeker" (the nominal goal-seeker proposes, the filter keeps to it)."""
    from sncbf_mj.controllers.compositions import resolve
    cfg = resolve(config)
    proposer = None
    if nominal == "goal_seeker":
        from sncbf_mj.controllers.nominal import GoalSeekingController
        seeker = GoalSeekingController(scenario.robot)
        proposer = ProposalNominal(scenario.robot, lambda obs: seeker(obs.ego, obs.goal))
    elif nominal != "planner":
        raise ValueError(f"sncbf: nominal must be 'planner' or 'goal_seeker', got {nominal!r}")
    return build_sncbf(scenario, generator, dynamics, barrier, cfg, proposer)
