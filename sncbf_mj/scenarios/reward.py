"""The dense navigation reward both RL adapters (Gymnasium, dm_env) hand out.

    r_t = (d_{t-1} - d_t) - COLLISION_PENALTY * (collision or flipped) + GOAL_BONUS * goal_reached

d is the robot's distance to the goal [m], so progress is rewarded per metre, as in
CrowdNav's shaped reward. A robot that tips over (StepInfo.upright False) is a failure
like a collision. An episode terminates on collision, flip or goal and is truncated at
the time limit.
"""
from __future__ import annotations

from sncbf_mj.scenarios.base import StepInfo

COLLISION_PENALTY = 10.0
GOAL_BONUS = 10.0


def navigation_reward(previous_distance: float, distance: float, info: StepInfo) -> float:
    """Reward of one control period; distances [m] to the goal before and after it."""
    r = previous_distance - distance
    r -= COLLISION_PENALTY * (info.collision or not info.upright)
    r += GOAL_BONUS * info.goal_reached
    return float(r)


def terminated(info: StepInfo) -> bool:
    return bool(info.collision or not info.upright or info.goal_reached)
