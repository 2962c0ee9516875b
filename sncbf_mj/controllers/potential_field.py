"""A reactive potential-field controller (Khatib 1986), model-free.

The attractive field pulls toward the goal with unit strength; each pedestrian within
`influence` [m] pushes with strength gain * (1/d - 1/influence) / d^2 along the line
from it to the robot. The summed field sets a virtual goal one metre ahead along it,
which the goal-seeking controller then steers to. With a small gain it is the nominal
controller with a high collision rate that SN-CBF trains from.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncbf_mj.controllers.base import Decision, register_controller
from sncbf_mj.controllers.nominal import GoalSeekingConfig, GoalSeekingController
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation


@dataclass(frozen=True)
class PotentialFieldConfig:
    gain: float = 0.5
    """Repulsion strength [m]."""
    influence: float = 1.5
    """[m] pedestrians farther than this from the robot exert no force."""
    seek: GoalSeekingConfig = GoalSeekingConfig()


def field(robot_xy: np.ndarray, goal: np.ndarray, ped_xy: np.ndarray,
          cfg: PotentialFieldConfig) -> np.ndarray:
    """(2,) direction of the summed potential field at the robot."""
    to_goal = goal[:2] - robot_xy
    force = to_goal / max(np.linalg.norm(to_goal), 1e-9)
    if len(ped_xy):
        away = robot_xy - ped_xy  # (P, 2)
        d = np.maximum(np.linalg.norm(away, axis=1), 1e-3)
        near = d < cfg.influence
        mag = cfg.gain * (1.0 / d[near] - 1.0 / cfg.influence) / d[near] ** 2
        force = force + (away[near] / d[near, None] * mag[:, None]).sum(0)
    return force


class PotentialFieldController:
    def __init__(self, robot: Robot, config: PotentialFieldConfig = PotentialFieldConfig(),
                 rng: np.random.Generator | None = None):
        self.config = config
        self.seeker = GoalSeekingController(robot, config.seek, rng)

    def __call__(self, state: np.ndarray, goal: np.ndarray, ped_xy: np.ndarray) -> np.ndarray:
        f = field(state[:2], goal, ped_xy, self.config)
        dist = np.linalg.norm(goal[:2] - state[:2])
        virtual = state[:2] + f / max(np.linalg.norm(f), 1e-9) * min(1.0, dist)
        return self.seeker(state, virtual)

    def reset(self, state: np.ndarray) -> None:
        pass

    def decide(self, obs: Observation) -> Decision:
        return Decision(self(obs.ego, obs.goal, obs.obstacles_world[:, -1, :2]), True, 1, float("nan"))


@register_controller("potential_field")
def _make(scenario, *, generator, gain: float = PotentialFieldConfig.gain) -> PotentialFieldController:
    """The reactive potential field on current obstacle positions (deterministic)."""
    return PotentialFieldController(scenario.robot, PotentialFieldConfig(gain=gain))
