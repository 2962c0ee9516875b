"""A Gymnasium wrapper around NavigationEnv, for users of RL libraries.

Observation: Dict(ego=Box(state_dim), goal=Box(2), pedestrians=Box(N, k, 4)), where
`pedestrians` is the robot-frame history (see sncbf_mj.scenarios.navigation).
Action: Box(robot.action_low, robot.action_high) in float32, rounded inward so that every
value inside it is accepted; out-of-range actions raise.
Reward: `sncbf_mj.scenarios.reward.navigation_reward` (progress toward the goal [m],
-10 on collision, +10 on reaching the goal). An episode terminates on goal,
collision or a flipped robot and truncates at the time limit.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv, Observation
from sncbf_mj.scenarios.reward import navigation_reward, terminated


def float32_inside(low: np.ndarray, high: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """float32 bounds rounded inward, so that every float32 in [low32, high32] lies in the
    float64 box [low, high] (float32(0.4) alone is 6e-9 above 0.4)."""
    lo, hi = low.astype(np.float32), high.astype(np.float32)
    lo = np.where(lo < low, np.nextafter(lo, np.float32(np.inf)), lo)
    hi = np.where(hi > high, np.nextafter(hi, np.float32(-np.inf)), hi)
    return lo.astype(np.float32), hi.astype(np.float32)


class GymNavigationEnv(gym.Env):
    metadata = {"render_modes": []}

    def __init__(self, config: NavConfig = NavConfig()):
        self.env = NavigationEnv(config)
        robot = self.env.robot
        n, k = self.env.n_obstacles, config.history_len
        self.action_space = spaces.Box(*float32_inside(robot.action_low, robot.action_high),
                                       dtype=np.float32)
        self.observation_space = spaces.Dict({
            "ego": spaces.Box(-np.inf, np.inf, (robot.state_dim,), np.float64),
            "goal": spaces.Box(-np.inf, np.inf, (2,), np.float64),
            "pedestrians": spaces.Box(-np.inf, np.inf, (n, k, 4), np.float64),
        })
        self._dist = 0.0

    def _obs(self, o: Observation) -> dict:
        return {"ego": o.ego, "goal": o.goal, "pedestrians": o.obstacles}

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)  # seeds self.np_random; the episode draws from it
        o = self.env.reset(rng=self.np_random)
        self._dist = float(self.env.robot.goal_distance(o.ego, o.goal))
        return self._obs(o), {}

    def step(self, action):
        o, info = self.env.step(action)
        dist = float(self.env.robot.goal_distance(o.ego, o.goal))
        reward = navigation_reward(self._dist, dist, info)
        self._dist = dist
        done = terminated(info)
        extra = {"collision": info.collision, "colliders": info.colliders,
                 "goal_reached": info.goal_reached, "min_distance": info.min_distance,
                 "time": info.time, "upright": info.upright, "tilt": info.tilt}
        return self._obs(o), reward, done, bool(info.timeout and not done), extra
