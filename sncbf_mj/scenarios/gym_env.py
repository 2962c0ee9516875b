"""A Gymnasium environment around NavigationEnv, for RL libraries (stable-baselines3 etc.).

    env = gymnasium.make("sncbf_mj/Navigation-v0", robot="car", n_pedestrians=6)
    env = gymnasium.make("sncbf_mj:sncbf_mj/Navigation-v0", ...)  # imports sncbf_mj first,
                                                   # as subprocess workers need
    env = GymNavigationEnv(robot="dubins", arena="crossing", n_pedestrians=60)
    env = GymNavigationEnv(config=NavConfig(...))          # any scenario

Observation: the fixed-size dict of `scenarios.rl_interface.RLInterface` (ego motion,
goal in the robot frame, the `nearest` pedestrians' robot-frame histories, padded and
masked): the same shapes at every density, none of them empty.
Action: Box(-1, 1, action_dim) float32, mapped linearly onto the robot's action box;
out-of-range actions raise.
Rendering: render_mode="rgb_array" makes `render()` return the MuJoCo camera's frame
(H, W, 3) uint8, following the robot, with its path and goal drawn, so that
`gymnasium.wrappers.RecordVideo` records episodes.
Reward: `scenarios.reward.navigation_reward` (progress toward the goal [m], -10 on
collision or a flip, +10 on reaching the goal; with discomfort_weight > 0, minus that
weight times how far the clearance is inside discomfort_distance [m]). An episode
terminates on goal, collision or a flip and truncates at the arena's time limit
(`max_episode_steps` control periods). The registered spec's max_episode_steps is the
default arena's 250 periods (25 s); for longer episodes (a time_limit override), pass
max_episode_steps to gymnasium.make, or gymnasium's TimeLimit truncates them at 250.

The env can be pickled and deep-copied (the MuJoCo world and the ORCA simulator are
rebuilt from the config and restored from a full snapshot).
"""
from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.scenarios.arenas import get_arena
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv, Observation
from sncbf_mj.scenarios.reward import navigation_reward, terminated
from sncbf_mj.scenarios.rl_interface import RLInterface

ENV_ID = "sncbf_mj/Navigation-v0"
DEFAULT_ARENA = "crossing"
RENDER_SIZE = (480, 480)
"""(width, height) [pixels] of render()'s frames."""
TRAIL_STEP = 0.1
"""[m] render()'s drawn path keeps points at least this far apart."""


def episode_steps(config: NavConfig) -> int:
    """Control periods in an episode that reaches the time limit."""
    return math.ceil(config.time_limit / config.control_dt - 1e-9)


class GymNavigationEnv(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(self, config: NavConfig | None = None, *, robot: str = "car",
                 n_pedestrians: int = 6, arena: str = DEFAULT_ARENA, nearest: int = 6,
                 history: int = 4, sensing_radius: float | None = RLInterface.sensing_radius,
                 discomfort_distance: float = 0.0, discomfort_weight: float = 0.0,
                 approach_features: bool = False, render_mode: str | None = None,
                 **nav_overrides):
        """config: a full NavConfig; else one is built from `arena`
        (scenarios.arenas.ARENAS), `robot`, `n_pedestrians` and NavConfig field
        overrides. nearest, history, sensing_radius, approach_features: see
        RLInterface. render_mode: None or "rgb_array"."""
        if config is None:
            if not hasattr(get_arena(arena), "nav_config"):
                raise ValueError(f"arena {arena!r} is not a square NavigationEnv arena; pass "
                                 "its scenario's NavConfig as config=")
            config = get_arena(arena).nav_config(robot, n_pedestrians, **nav_overrides)
        elif nav_overrides:
            raise ValueError(f"give either config or NavConfig overrides, not both "
                             f"(got {sorted(nav_overrides)})")
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"render_mode={render_mode!r}: choose None or one of "
                             f"{self.metadata['render_modes']}")
        self.render_mode = render_mode
        self._camera = None
        self._build(config, nearest, history, sensing_radius, discomfort_distance,
                    discomfort_weight, approach_features)

    def _build(self, config: NavConfig, nearest: int, history: int,
               sensing_radius: float | None, discomfort_distance: float = 0.0,
               discomfort_weight: float = 0.0, approach_features: bool = False) -> None:
        check_real("GymNavigationEnv.discomfort_distance", discomfort_distance, low=0.0)
        check_real("GymNavigationEnv.discomfort_weight", discomfort_weight, low=0.0)
        self.discomfort = (float(discomfort_distance), float(discomfort_weight))
        self.config = config
        self.env = NavigationEnv(config)
        self.interface = RLInterface(self.env.robot, nearest, history, sensing_radius,
                                     approach_features=approach_features)
        self.action_space = self.interface.action_space
        self.observation_space = self.interface.observation_space
        self.metadata = {**type(self).metadata, "render_fps": 1.0 / config.control_dt}
        self.max_episode_steps = episode_steps(config)
        self._dist = 0.0
        self._started = False
        self._trail: list[np.ndarray] = []
        self._goal = np.zeros(2)

    def _obs(self, o: Observation) -> dict:
        return self.interface.observation(o, self.env.n_movers)

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)  # seeds self.np_random; the episode draws from it
        o = self.env.reset(rng=self.np_random)
        self._dist = float(self.env.robot.goal_distance(o.ego, o.goal))
        self._started = True
        self._trail, self._goal = [], np.asarray(o.goal, dtype=float)[:2].copy()
        self._record(o)
        return self._obs(o), {}

    def restart_from_scene(self) -> dict:
        """Take the scenario's current state, arranged by hand (a scripted scene), as the
        episode's start: the reward's distance to the goal and the drawn path restart
        from here. Returns the observation."""
        o = self.env.observation()
        self._dist = float(self.env.robot.goal_distance(o.ego, o.goal))
        self._trail, self._goal = [], np.asarray(o.goal, dtype=float)[:2].copy()
        self._record(o)
        return self._obs(o)

    def _record(self, o: Observation) -> None:
        xy = np.asarray(o.ego[:2], dtype=float).copy()
        if not self._trail or np.linalg.norm(xy - self._trail[-1]) >= TRAIL_STEP:
            self._trail.append(xy)
        self._robot_xy = xy

    def render(self):
        """render_mode "rgb_array": the frame (H, W, 3) uint8 of the current state; None
        without a render mode."""
        if self.render_mode is None:
            return None
        if not self._started:
            raise RuntimeError("call reset() before render()")
        if self._camera is None:
            from sncbf_mj.sim.camera import SceneCamera
            self._camera = SceneCamera(self.env.model, *RENDER_SIZE)
        return self._camera.render(self.env.data, self._robot_xy, self._goal,
                                   np.array(self._trail + [self._robot_xy]))

    def close(self) -> None:
        if self._camera is not None:
            self._camera.close()
            self._camera = None

    def step(self, action):
        o, info = self.env.step(self.interface.to_robot_action(action))
        dist = float(self.env.robot.goal_distance(o.ego, o.goal))
        reward = navigation_reward(self._dist, dist, info, *self.discomfort)
        self._dist = dist
        self._record(o)
        done = terminated(info)
        extra = {"collision": info.collision, "colliders": info.colliders,
                 "goal_reached": info.goal_reached, "min_distance": info.min_distance,
                 "time": info.time, "upright": info.upright, "tilt": info.tilt,
                 "is_success": bool(info.goal_reached and not info.collision)}
        return self._obs(o), reward, done, bool(info.timeout and not done), extra

    # -- pickling: rebuild the world, then restore the snapshot ------------------------
    def __getstate__(self) -> dict:
        return {"config": self.config, "nearest": self.interface.nearest,
                "history": self.interface.history,
                "sensing_radius": self.interface.sensing_radius, "dist": self._dist,
                "discomfort": self.discomfort, "render_mode": self.render_mode,
                "approach_features": self.interface.approach_features,
                "np_random": (self._np_random.bit_generator.state
                              if self._np_random is not None else None),
                "world": self.env.get_world_state() if self._started else None,
                "drawing": (list(self._trail), self._goal, getattr(self, "_robot_xy", None))}

    def __setstate__(self, state: dict) -> None:
        self.render_mode, self._camera = state.get("render_mode"), None
        self._build(state["config"], state["nearest"], state["history"], state["sensing_radius"],
                    *state.get("discomfort", (0.0, 0.0)), state.get("approach_features", False))
        if state["np_random"] is not None:
            self._np_random = np.random.default_rng()
            self._np_random.bit_generator.state = state["np_random"]
        if state["world"] is not None:
            # an episode drawn from np_random binds the scenario and its mover to that one
            # generator, as in the original; the snapshot then restores its state
            self.env.reset(rng=self.np_random)
            self.env.set_world_state(state["world"])
            self._dist, self._started = state["dist"], True
        if "drawing" in state:
            trail, self._goal, robot_xy = state["drawing"]
            self._trail = list(trail)
            if robot_xy is not None:
                self._robot_xy = robot_xy

