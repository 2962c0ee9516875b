"""The highway table's other rows, as meta-action controllers: a trained DQN
(stable-baselines3, on highway-env's Kinematics observation) and a constant meta-action
(IDLE every decision: the traffic's own avoidance, a reference).

    make_controller("highway_dqn", highway_env, policy="checkpoints/highway_dqn_v6.zip")
    make_controller("highway_idle", highway_env)
"""
from __future__ import annotations

import numpy as np

from sncbf_mj.controllers.base import Decision, register_controller
from sncbf_mj.scenarios.highway_gym import kinematics_observation
from sncbf_mj.scenarios.meta_actions import IDLE, check_meta_action


class ConstantMetaAction:
    """The same meta-action every decision."""

    def __init__(self, action: int = IDLE):
        self.action = check_meta_action(action)

    def reset(self, state: np.ndarray) -> None:
        pass

    def decide(self, obs) -> Decision:
        return Decision(self.action, True, 1, float("nan"))


class DQNMetaActions:
    """A stable-baselines3 DQN's greedy meta-action on the Kinematics observation of the
    HighwayObservation (scenarios.highway_gym)."""

    def __init__(self, model, road_half_width: float):
        """model: a loaded stable_baselines3.DQN; road_half_width [m]."""
        self.model, self.road_half_width = model, road_half_width

    def reset(self, state: np.ndarray) -> None:
        pass

    def decide(self, obs) -> Decision:
        features = kinematics_observation(obs, self.road_half_width)
        action = int(self.model.predict(features, deterministic=True)[0])
        return Decision(action, True, 1, float("nan"))


@register_controller("highway_idle", actions="meta")
def highway_idle(scenario, *, generator=None, action: int = IDLE) -> ConstantMetaAction:
    return ConstantMetaAction(action)


@register_controller("highway_dqn", actions="meta")
def highway_dqn(scenario, *, generator=None, policy=None) -> DQNMetaActions:
    """policy: a DQN checkpoint path (experiments.train_highway_dqn) or a loaded model."""
    from pathlib import Path
    if policy is None:
        raise ValueError("highway_dqn needs policy=: a DQN checkpoint "
                         "(checkpoints/highway_dqn_v6.zip, made by python -m experiments.train_highway_dqn)")
    if isinstance(policy, (str, Path)):
        if not Path(policy).is_file():
            raise FileNotFoundError(f"no DQN checkpoint at {policy}; train it with "
                                    "`python -m experiments.train_highway_dqn`")
        from stable_baselines3 import DQN
        policy = DQN.load(policy, device="cpu")
    return DQNMetaActions(policy, scenario.road_half_width)
