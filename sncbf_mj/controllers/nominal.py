"""The nominal goal-seeking controller: head for the goal, ignore obstacles.

It reads only the observation (pose, velocity, goal) and the robot's action bounds: no
model of the dynamics. Car and Dubins: speed ramped by goal distance, steering (turn
rate) proportional to the heading error. Single integrator: velocity toward the goal (holonomic: as speed and direction).
Double integrator: acceleration toward that velocity. Everything is clipped to bounds. This is the
"nominal controller with a high collision rate" that the paper trains from.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncbf_mj.controllers.base import Decision, register_controller
from sncbf_mj.robots.base import Robot
from sncbf_mj.robots.point import DoubleIntegrator, Holonomic, polar_from_velocity
from sncbf_mj.scenarios.base import Observation


@dataclass(frozen=True)
class GoalSeekingConfig:
    cruise_speed: float = 1.2
    """[m/s] speed far from the goal (used as a fraction of the top speed if larger)."""
    heading_gain: float = 1.5
    """[rad/rad] steering (or turn rate) per radian of heading error."""
    velocity_gain: float = 2.0
    """[1/s] double integrator: acceleration per unit of velocity error."""
    slow_radius: float = 1.0
    """[m] within this distance of the goal the speed ramps down linearly."""
    noise: float = 0.0
    """Std of Gaussian noise added to each action, as a fraction of its range."""


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


class GoalSeekingController:
    def __init__(self, robot: Robot, config: GoalSeekingConfig = GoalSeekingConfig(),
                 rng: np.random.Generator | None = None):
        if config.noise > 0 and rng is None:
            raise ValueError("a noisy controller needs an rng")
        self.robot = robot
        self.config = config
        self.rng = rng

    def __call__(self, state: np.ndarray, goal: np.ndarray) -> np.ndarray:
        robot, cfg = self.robot, self.config
        to_goal = np.asarray(goal)[:2] - state[:2]
        dist = float(np.linalg.norm(to_goal))
        ramp = min(1.0, dist / cfg.slow_radius)
        if robot.heading_control:  # car (speed, steer) and Dubins (speed, turn rate)
            err = float(wrap_angle(np.arctan2(to_goal[1], to_goal[0]) - state[2]))
            speed = min(cfg.cruise_speed, robot.action_high[0]) * ramp
            speed *= max(0.2, np.cos(err))  # slow down while turning toward the goal
            action = np.array([speed, cfg.heading_gain * err])
        else:
            v_des = to_goal / max(dist, 1e-9) * cfg.cruise_speed * ramp
            if isinstance(robot, DoubleIntegrator):
                action = cfg.velocity_gain * (v_des - state[3:5])
            elif isinstance(robot, Holonomic):  # (speed, direction)
                action = polar_from_velocity(v_des, robot.action_high[0])
            else:
                action = v_des
        if cfg.noise > 0:
            action = action + self.rng.normal(0.0, cfg.noise, 2) * (robot.action_high - robot.action_low)
        return np.clip(action, robot.action_low, robot.action_high)


class NominalController:
    """The goal-seeking controller behind the Controller protocol (always feasible)."""

    def __init__(self, seeker: GoalSeekingController):
        self.seeker = seeker

    def reset(self, state: np.ndarray) -> None:
        pass

    def decide(self, obs: Observation) -> Decision:
        return Decision(self.seeker(obs.ego, obs.goal), True, 1, float("nan"))


@register_controller("nominal")
def _make(scenario, *, generator, cruise_speed: float = GoalSeekingConfig.cruise_speed) -> NominalController:
    """The goal-seeker with no noise (deterministic: the generator is unused)."""
    return NominalController(GoalSeekingController(scenario.robot,
                                                   GoalSeekingConfig(cruise_speed=cruise_speed)))
