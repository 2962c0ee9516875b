"""Controllers a user might bring to experiments.suite, for its tests."""
import numpy as np

from sncbf_mj.controllers.base import Decision
from sncbf_mj.robots.kinematics import velocity_to_action


class Straight:
    """Drives at the goal with the analytic kinematics (what a model-free method may not)."""

    def __init__(self, scenario):
        self.robot = scenario.robot

    def reset(self, state):
        pass

    def decide(self, obs):
        v = np.asarray(obs.goal) - obs.ego[:2]
        a = velocity_to_action(self.robot.name, obs.ego, v / max(np.linalg.norm(v), 1e-6),
                               heading_gain=2.0, velocity_gain=2.0)
        a = np.clip(a, self.robot.action_low, self.robot.action_high)
        return Decision(a, True, 1, float("nan"))


class NaNAfter(Straight):
    """Returns a NaN action from its third decision on."""

    def reset(self, state):
        self.n = 0

    def decide(self, obs):
        self.n += 1
        return Decision(np.full(len(self.robot.action_low), np.nan), True, 1, float("nan")) \
            if self.n >= 3 else Decision(np.zeros(len(self.robot.action_low)), True, 1, float("nan"))


def straight(scenario, *, generator):
    return Straight(scenario)


def nan_after(scenario, *, generator):
    return NaNAfter(scenario)
