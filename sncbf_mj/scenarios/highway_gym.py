"""The highway scenario as a gymnasium env, for DQN (stable-baselines3), in highway-env's
form: its five meta-actions, its Kinematics observation and its highway-v0 reward.

Observation (VEHICLES_OBSERVED, 5) float32, rows (presence, x, y, vx, vy):
    row 0     the ego: 1, 0, y / road half width, vx / 40, vy / 40   (world frame)
    rows 1..  the nearest traffic vehicles within OBSERVE_RANGE, nearest first:
              1, dx / 100, dy / 16, dvx / 40, dvy / 40 relative to the ego; zero rows pad.
Action: Discrete(5), meta_actions.DQN_ACTIONS (LANE_LEFT, IDLE, LANE_RIGHT, FASTER, SLOWER).
Reward (highway-v0's defaults): -1 x collision + 0.1 x lane / (lanes - 1) (rightmost
lane: 0.1) + 0.4 x clip((v - 20) / 10, 0, 1), mapped from [-1, 0.5] onto [0, 1] and
zero off the road. An episode ends at a collision, off the road or after 40 s.
"""
from __future__ import annotations

import gymnasium as gym
import numpy as np

from sncbf_mj.scenarios.highway import HighwayConfig, HighwayEnv
from sncbf_mj.scenarios.meta_actions import DQN_ACTIONS

VEHICLES_OBSERVED = 5
OBSERVE_RANGE = 100.0  # [m]
COLLISION_REWARD, RIGHT_LANE_REWARD, HIGH_SPEED_REWARD = -1.0, 0.1, 0.4
REWARD_SPEED_RANGE = (20.0, 30.0)  # [m/s]


def kinematics_observation(obs, road_half_width: float) -> np.ndarray:
    """(VEHICLES_OBSERVED, 5) float32 from a HighwayObservation (the ego's state, each
    vehicle's latest x, y, vx, vy), see the module docstring; road_half_width [m]."""
    ego = obs.ego
    c, s = np.cos(ego[2]), np.sin(ego[2])
    ego_v = np.array([c * ego[3] - s * ego[4], s * ego[3] + c * ego[4]])
    out = np.zeros((VEHICLES_OBSERVED, 5), dtype=np.float32)
    out[0] = [1.0, 0.0, ego[1] / road_half_width, ego_v[0] / 40.0, ego_v[1] / 40.0]
    latest = obs.obstacles_world[:, -1]
    if len(latest):
        rel = latest[:, :2] - ego[:2]
        dist = np.hypot(rel[:, 0], rel[:, 1])
        near = np.flatnonzero(dist <= OBSERVE_RANGE)
        near = near[np.argsort(dist[near], kind="stable")][:VEHICLES_OBSERVED - 1]
        dv = latest[near, 2:] - ego_v
        rows = np.column_stack([np.ones(len(near)), rel[near, 0] / 100.0, rel[near, 1] / 16.0,
                                dv[:, 0] / 40.0, dv[:, 1] / 40.0])
        out[1:1 + len(near)] = rows
    return out


def highway_reward(env: HighwayEnv, info) -> float:
    lanes = env.config.traffic.lanes
    lo, hi = REWARD_SPEED_RANGE
    r = (COLLISION_REWARD * info.collision + RIGHT_LANE_REWARD * info.lane / max(lanes - 1, 1)
         + HIGH_SPEED_REWARD * float(np.clip((info.speed - lo) / (hi - lo), 0.0, 1.0)))
    r = (r - COLLISION_REWARD) / (HIGH_SPEED_REWARD + RIGHT_LANE_REWARD - COLLISION_REWARD)
    return 0.0 if info.off_road else float(r)


class HighwayGymEnv(gym.Env):
    """`HighwayGymEnv(vehicles=6)`; reset(seed) seeds the episode stream."""

    metadata = {"render_modes": []}

    def __init__(self, vehicles: int = 6, config: HighwayConfig | None = None):
        self.config = config or HighwayConfig(vehicles=vehicles)
        self.env = HighwayEnv(self.config)
        self.action_space = gym.spaces.Discrete(len(DQN_ACTIONS))
        # every feature is within +-2 (velocities differ by at most 80 m/s; the episode
        # ends when the ego leaves the road); +-5 bounds them with room to spare
        self.observation_space = gym.spaces.Box(-5.0, 5.0, (VEHICLES_OBSERVED, 5), np.float32)
        self._episodes = np.random.default_rng(0)

    def reset(self, *, seed: int | None = None, options=None):
        super().reset(seed=seed)
        if seed is not None:
            self._episodes = np.random.default_rng(seed)
        obs = self.env.reset(rng=np.random.default_rng(int(self._episodes.integers(2 ** 62))))
        return kinematics_observation(obs, self.env.road_half_width), {}

    def step(self, action):
        if not self.action_space.contains(action) and not (np.ndim(action) == 0 and int(action) in range(5)):
            raise ValueError(f"action {action!r} is not one of {dict(enumerate(DQN_ACTIONS))}")
        obs, info = self.env.step(int(action))
        reward = highway_reward(self.env, info)
        terminated = info.failure
        truncated = info.timeout and not terminated
        return (kinematics_observation(obs, self.env.road_half_width), reward, terminated, truncated,
                {"collision": info.collision, "speed": info.speed, "lane": info.lane})
