"""S-MPC: sampling-based model-predictive control with the learned dynamics (paper Sec. VII).

A tree of depth d and branching b: the root expands b candidate actions (the previous
and the stop action among them), and every node below expands b uniform actions, so
the tree has b^d leaves. The learned dynamics predict each level in one batched pass.
Obstacles are predicted by constant velocity from their observed histories (their last
state); nothing of ORCA is known. A branch costs the sum over its predicted states of
the potential field U (`controllers.potential`) against the obstacles predicted for that
time; the first action of the cheapest branch is applied.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from sncbf_mj.common.validation import check_int
from sncbf_mj.controllers.base import (Decision, register_controller, resolve_dynamics,
                                       sample_candidates, scenario_control_dt, to_action,
                                       uniform_actions)
from sncbf_mj.controllers.potential import PotentialConfig, potential
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation

DEPTHS = (1, 2, 3)
BRANCHINGS = (8, 16, 32)
"""The settings grid of the paper's Fig. 6, plot 4."""


@dataclass(frozen=True)
class SMPCConfig:
    depth: int = 2
    """d: control periods the tree looks ahead."""
    branching: int = 16
    """b: actions expanded per node (b^d leaves)."""
    potential: PotentialConfig = field(default_factory=PotentialConfig)
    obstacle_radius: float = 0.3
    control_dt: float = 0.1
    """[s] the control period, for the obstacles' constant-velocity prediction."""

    def __post_init__(self):
        check_int("SMPCConfig.depth", self.depth, low=1, high=4)
        check_int("SMPCConfig.branching", self.branching, low=3, high=64)


class SamplingMPCController:
    def __init__(self, robot: Robot, dynamics: DynamicsModel, config: SMPCConfig = SMPCConfig(),
                 generator: torch.Generator | None = None):
        self.robot, self.dynamics, self.config = robot, dynamics, config
        self.gen = generator if generator is not None else torch.Generator().manual_seed(0)
        self.previous = robot.stop_action(np.zeros(robot.state_dim))
        self.level_sizes: list[int] = []
        """Nodes predicted at each depth in the last decision (b, b^2, ..., b^d)."""

    def reset(self, state: np.ndarray) -> None:
        self.previous = self.robot.stop_action(state)

    @torch.no_grad()
    def decide(self, obs: Observation) -> Decision:
        cfg, b, state = self.config, self.config.branching, obs.ego
        goal = torch.as_tensor(obs.goal, dtype=torch.float32)
        last = torch.as_tensor(obs.obstacles_world[:, -1], dtype=torch.float32)  # (P, 4)
        root = sample_candidates(self.robot, b, self.previous, state, self.gen)  # (b, m)
        states = self.dynamics.predict(torch.as_tensor(state, dtype=torch.float32), root)
        first = torch.arange(b)
        cost = torch.zeros(b)
        self.level_sizes = []
        for level in range(1, cfg.depth + 1):
            if level > 1:  # expand every node by b uniform actions, one batched prediction
                acts = uniform_actions(self.robot, (len(states), b), self.gen)
                states = self.dynamics.predict(states.repeat_interleave(b, 0), acts.reshape(-1, acts.shape[-1]))
                cost = cost.repeat_interleave(b)
                first = first.repeat_interleave(b)
            obstacles = last[:, :2] + level * cfg.control_dt * last[:, 2:]
            cost = cost + potential(states[:, :2], goal, obstacles, cfg.obstacle_radius,
                                    self.robot.radius, cfg.potential)
            self.level_sizes.append(len(states))
        i = int(first[int(torch.argmin(cost))])
        action = to_action(self.robot, root[i])
        self.previous = action
        return Decision(action, True, b, float("nan"))


@register_controller("smpc")
def _make(scenario, *, generator, dynamics="", depth: int = SMPCConfig.depth,
          branching: int = SMPCConfig.branching) -> SamplingMPCController:
    """S-MPC: dynamics is a checkpoint path or a loaded model."""
    robot = scenario.robot
    cfg = SMPCConfig(depth=depth, branching=branching, obstacle_radius=scenario.obstacle_radius(),
                     control_dt=scenario.config.control_dt)
    return SamplingMPCController(robot, resolve_dynamics(dynamics, robot,
                                                               scenario_control_dt(scenario)),
                                 cfg, generator)
