"""S-PFM: the sampling-based potential-field baseline (paper Sec. VII).

Same candidates and learned-dynamics predictions as the SN-CBF controller; each
predicted next state is scored by an attractive term (distance to the goal) plus a
repulsive term per pedestrian within `influence`:
    U(x') = |x' - goal| + eta * sum_j (1/d_j - 1/influence)^2,
where d_j is the predicted clearance between robot and pedestrian j's current disc.
The candidate with the lowest U is applied; there is no notion of infeasibility.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sncbf_mj.controllers.base import (Decision, register_controller, resolve_dynamics,
                                       sample_candidates, scenario_control_dt, to_action)
from sncbf_mj.controllers.potential import PotentialConfig, potential
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.scenarios.base import Observation
from sncbf_mj.robots.base import Robot


@dataclass(frozen=True)
class SPFMConfig:
    candidates: int = 128
    potential: PotentialConfig = PotentialConfig()
    obstacle_radius: float = 0.3
    """[m] radius of the obstacles' discs (the factory takes it from the scenario)."""


class SamplingPFMController:
    def __init__(self, robot: Robot, dynamics: DynamicsModel, config: SPFMConfig = SPFMConfig(),
                 generator: torch.Generator | None = None):
        self.robot, self.dynamics, self.config = robot, dynamics, config
        self.gen = generator if generator is not None else torch.Generator().manual_seed(0)
        self.previous = robot.stop_action(np.zeros(robot.state_dim))

    def reset(self, state: np.ndarray) -> None:
        self.previous = self.robot.stop_action(state)

    @torch.no_grad()
    def decide(self, obs: Observation) -> Decision:
        cfg, state = self.config, obs.ego
        actions = sample_candidates(self.robot, cfg.candidates, self.previous, state, self.gen)
        nxt = self.dynamics.predict(torch.as_tensor(state, dtype=torch.float32), actions)
        goal = torch.as_tensor(obs.goal, dtype=torch.float32)
        obstacles = torch.as_tensor(obs.obstacles_world[:, -1, :2], dtype=torch.float32)
        cost = potential(nxt[:, :2], goal, obstacles, cfg.obstacle_radius, self.robot.radius,
                         cfg.potential)
        i = int(torch.argmin(cost))
        action = to_action(self.robot, actions[i])
        self.previous = action
        return Decision(action, True, len(actions), float("nan"))


@register_controller("spfm")
def _make(scenario, *, generator, dynamics="", candidates: int = 128) -> SamplingPFMController:
    """S-PFM: dynamics is a checkpoint path or a loaded model."""
    robot = scenario.robot
    cfg = SPFMConfig(candidates=candidates, obstacle_radius=scenario.obstacle_radius())
    return SamplingPFMController(robot, resolve_dynamics(dynamics, robot,
                                                               scenario_control_dt(scenario)),
                                 cfg, generator)
