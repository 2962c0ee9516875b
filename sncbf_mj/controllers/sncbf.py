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
     the step is a control failure.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sncbf_mj.controllers.base import (Decision, register_controller, resolve_barrier,
                                       resolve_dynamics, sample_candidates, score_candidates,
                                       to_action)
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation


@dataclass(frozen=True)
class SNCBFControllerConfig:
    candidates: int = 128
    """l: actions scored per step, previous and stop action included."""

    def __post_init__(self):
        if self.candidates < 3:
            raise ValueError(f"candidates must be >= 3 (random ones + previous + stop), "
                             f"got {self.candidates}")


class SNCBFController:
    def __init__(self, robot: Robot, dynamics: DynamicsModel, barrier,
                 config: SNCBFControllerConfig = SNCBFControllerConfig(),
                 generator: torch.Generator | None = None):
        """barrier: an SNCBF or SNCBFEnsemble; its `trained_with` gives b and the radius."""
        self.robot, self.dynamics, self.barrier, self.config = robot, dynamics, barrier, config
        self.b_clip = barrier.trained_with.gamma
        self.sensing_radius = barrier.trained_with.sensing_radius
        self.gen = generator if generator is not None else torch.Generator().manual_seed(0)
        self.previous = np.asarray(robot.stop_action(np.zeros(robot.state_dim)), dtype=float)

    def reset(self, state: np.ndarray) -> None:
        self.previous = self.robot.stop_action(state)

    def candidates(self, state: np.ndarray) -> torch.Tensor:
        return sample_candidates(self.robot, self.config.candidates, self.previous, state, self.gen)

    def scores(self, state: np.ndarray, histories: np.ndarray, actions: torch.Tensor):
        """(next states (l, n), aggregated barrier (l,)) for candidate actions."""
        return score_candidates(self.dynamics, self.barrier, state, histories, actions,
                                self.sensing_radius, self.b_clip)

    def decide(self, obs: Observation) -> Decision:
        state = obs.ego
        actions = self.candidates(state)
        nxt, agg = self.scores(state, obs.obstacles_world, actions)
        feasible = agg > 0
        if not feasible.any():
            action = self.robot.stop_action(state)
            self.previous = action
            return Decision(action, False, 0, 0.0)
        dist = torch.linalg.norm(nxt[:, :2] - torch.as_tensor(obs.goal, dtype=torch.float32), dim=1)
        dist[~feasible] = torch.inf
        i = int(torch.argmin(dist))
        action = to_action(self.robot, actions[i])
        self.previous = action
        return Decision(action, True, int(feasible.sum()), float(agg[i]))


@register_controller("sncbf")
def _make(scenario, *, generator, dynamics="", barrier="", candidates: int = 128) -> SNCBFController:
    """SN-CBF: dynamics and barrier are checkpoint paths (barrier: comma-separated for an
    ensemble) or loaded models; the scenario's history length must match the barrier's."""
    robot = scenario.robot
    k = scenario.config.history_len if hasattr(scenario, "config") else None
    return SNCBFController(robot, resolve_dynamics(dynamics, robot),
                           resolve_barrier(barrier, robot, history_len=k),
                           SNCBFControllerConfig(candidates), generator)
