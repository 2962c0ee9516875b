"""G-PFM: the gradient-based potential-field baseline (paper Sec. VII).

**Uses analytic dynamics**: the one controller that does, as the paper says it must.

The desired velocity follows the potential's negative gradient,
    v_des = -grad U(p) / |grad U(p)| * min(cruise, top speed, goal_gain * |p - goal|),
(U as in `controllers.potential`, on the obstacles' current positions), and the robot's
known kinematics (`robots.kinematics.velocity_to_action`) turn it into an action,
clipped to the bounds (the field can ask for more than the robot has).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sncbf_mj.controllers.base import Decision, register_controller
from sncbf_mj.controllers.potential import PotentialConfig, potential_gradient
from sncbf_mj.robots import kinematics
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation

USES_ANALYTIC_DYNAMICS = True


@dataclass(frozen=True)
class GPFMConfig:
    potential: PotentialConfig = field(default_factory=PotentialConfig)
    cruise_speed: float = 1.2
    """[m/s] speed along the field far from the goal (capped at the robot's top speed)."""
    goal_gain: float = 1.0
    """[1/s] speed per metre to the goal near it."""
    heading_gain: float = 2.0
    """[1/s] turn rate per radian of heading error (car and Dubins)."""
    velocity_gain: float = 2.0
    """[1/s] double integrator: acceleration per unit of velocity error."""
    obstacle_radius: float = 0.3


class GradientPFMController:
    """Uses the robot's analytic kinematics (see the module docstring)."""

    uses_analytic_dynamics = USES_ANALYTIC_DYNAMICS

    def __init__(self, robot: Robot, config: GPFMConfig = GPFMConfig()):
        if robot.name not in kinematics.MODELED:
            raise ValueError(f"G-PFM has no analytic model of robot {robot.name!r}")
        self.robot, self.config = robot, config

    def reset(self, state: np.ndarray) -> None:
        pass

    def desired_velocity(self, obs: Observation) -> np.ndarray:
        cfg, p = self.config, obs.ego[:2]
        g = potential_gradient(p, obs.goal, obs.obstacles_world[:, -1, :2], cfg.obstacle_radius,
                               self.robot.radius, cfg.potential)
        top = float(self.robot.action_high[0])  # speed, or a velocity / acceleration component
        speed = min(cfg.cruise_speed, top, cfg.goal_gain * float(np.linalg.norm(obs.goal - p)))
        return -g / max(np.linalg.norm(g), 1e-9) * speed

    def decide(self, obs: Observation) -> Decision:
        cfg, robot = self.config, self.robot
        action = kinematics.velocity_to_action(robot.name, obs.ego, self.desired_velocity(obs),
                                               cfg.heading_gain, cfg.velocity_gain)
        return Decision(np.clip(action, robot.action_low, robot.action_high), True, 1, float("nan"))


@register_controller("gpfm")
def _make(scenario, *, generator, cruise_speed: float = GPFMConfig.cruise_speed) -> GradientPFMController:
    """G-PFM (uses analytic dynamics; deterministic)."""
    return GradientPFMController(scenario.robot, GPFMConfig(cruise_speed=cruise_speed,
                                                            obstacle_radius=scenario.obstacle_radius()))
