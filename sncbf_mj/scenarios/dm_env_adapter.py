"""A `dm_env.Environment` over any navigation scenario, for dm_control and Acme agents.

Observation: a dict of float64 arrays, `ego` (state_dim,), `goal` (2,) in the world
frame, and `obstacles` (N, k, 4), the robot-frame history (scenarios.base). Action: a
float64 BoundedArray with the robot's bounds; every value inside them is accepted.
Reward: `scenarios.reward.navigation_reward`. A collision or the goal ends the episode
with discount 0 (`termination`); the time limit ends it with discount 1 (`truncation`).
After a LAST step the next `step` starts a new episode, as dm_env requires.
"""
from __future__ import annotations

import dm_env
import numpy as np
from dm_env import specs

from sncbf_mj.scenarios.base import MujocoScenario, Observation
from sncbf_mj.scenarios.reward import navigation_reward, terminated


class DmEnvAdapter(dm_env.Environment):
    def __init__(self, scenario: MujocoScenario, seed: int = 0):
        """Episodes draw from one np.random.Generator seeded with `seed`."""
        self.scenario = scenario
        self._rng = np.random.default_rng(seed)
        self._needs_reset = True
        self._distance = 0.0

    def _observation(self, o: Observation) -> dict:
        return {"ego": np.asarray(o.ego, dtype=np.float64),
                "goal": np.asarray(o.goal, dtype=np.float64),
                "obstacles": np.asarray(o.obstacles, dtype=np.float64)}

    def restart_from_scene(self) -> None:
        """Take the scenario's current state, arranged by hand (a scripted scene), as the
        episode's start: the reward's distance to the goal is measured from here."""
        o = self.scenario.observation()
        self._distance = float(self.scenario.robot.goal_distance(o.ego, o.goal))

    def reset(self) -> dm_env.TimeStep:
        o = self.scenario.reset(rng=self._rng)
        self._distance = float(self.scenario.robot.goal_distance(o.ego, o.goal))
        self._needs_reset = False
        return dm_env.restart(self._observation(o))

    def step(self, action) -> dm_env.TimeStep:
        if self._needs_reset:
            return self.reset()
        o, info = self.scenario.step(np.asarray(action, dtype=np.float64))
        distance = float(self.scenario.robot.goal_distance(o.ego, o.goal))
        reward = navigation_reward(self._distance, distance, info)
        self._distance = distance
        obs = self._observation(o)
        if terminated(info):
            self._needs_reset = True
            return dm_env.termination(reward, obs)
        if info.timeout:
            self._needs_reset = True
            return dm_env.truncation(reward, obs)
        return dm_env.transition(reward, obs)

    def observation_spec(self) -> dict:
        robot = self.scenario.robot
        n, k = self.scenario.n_obstacles, self.scenario.history_len
        return {"ego": specs.Array((robot.state_dim,), np.float64, "ego"),
                "goal": specs.Array((2,), np.float64, "goal"),
                "obstacles": specs.Array((n, k, 4), np.float64, "obstacles")}

    def action_spec(self) -> specs.BoundedArray:
        robot = self.scenario.robot
        return specs.BoundedArray((robot.action_dim,), np.float64, robot.action_low,
                                  robot.action_high, name="action")
