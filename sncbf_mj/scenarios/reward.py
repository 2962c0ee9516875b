"""The dense navigation reward both RL adapters (Gymnasium, dm_env) hand out.

    r_t = (d_{t-1} - d_t) - COLLISION_PENALTY * (collision or flipped) + GOAL_BONUS * goal_reached
          - w * max(0, d_c - clearance)        (the optional discomfort term, off by default)

d is the robot's distance to the goal [m], so progress is rewarded per metre, as in
CrowdNav's shaped reward. A robot that tips over (StepInfo.upright False) is a failure
like a collision. An episode terminates on collision, flip or goal and is truncated at
the time limit.

The discomfort term is CrowdNav's (Chen et al. 2019: a penalty that grows as the robot
comes within d_c = 0.2 m of a human): `discomfort_weight` w [per m per period] times how
far the exact clearance between the robot's and the obstacles' geoms (StepInfo.clearance
[m]) is inside `discomfort_distance` d_c [m]. It gives a signal before a contact does.
"""
from __future__ import annotations

from sncbf_mj.scenarios.base import StepInfo

COLLISION_PENALTY = 10.0
GOAL_BONUS = 10.0


def navigation_reward(previous_distance: float, distance: float, info: StepInfo,
                      discomfort_distance: float = 0.0, discomfort_weight: float = 0.0) -> float:
    """Reward of one control period; distances [m] to the goal before and after it."""
    r = previous_distance - distance
    if discomfort_weight:
        r -= discomfort_weight * max(0.0, discomfort_distance - info.clearance)
    r -= COLLISION_PENALTY * (info.collision or not info.upright)
    r += GOAL_BONUS * info.goal_reached
    return float(r)


def terminated(info: StepInfo) -> bool:
    return bool(info.collision or not info.upright or info.goal_reached)
