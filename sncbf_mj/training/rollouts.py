"""Transitions (state, action, next state) collected from MuJoCo physics.

Exploration mixes three controls, per episode: uniform random actions, smooth random
actions (an Ornstein-Uhlenbeck process over the action box) and a noisy goal-seeker.
Half of the episodes have pedestrians around the robot (their contacts push it), half
have none. Arrays are stored in one .npz with a provenance JSON beside it.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from tqdm import tqdm

from sncbf_mj.controllers.nominal import GoalSeekingConfig, GoalSeekingController
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.common.io import git_hash, write_atomic, write_json_atomic

MODES = ("random", "smooth", "goal_seeking")


@dataclass(frozen=True)
class RolloutConfig:
    robot: str = "car"
    episodes: int = 60
    steps: int = 100
    """Control steps per episode."""
    pedestrians: int = 6
    """Pedestrians in the episodes that have a crowd (every other episode)."""
    arena_half_size: float = 6.0
    control_dt: float = 0.1
    """[s] control period of every transition (a learned model serves scenarios with it)."""
    smooth_theta: float = 0.3
    """OU mean reversion per step for smooth random actions."""
    smooth_sigma: float = 0.25
    """OU noise per step, as a fraction of the action range."""
    seed: int = 0


@dataclass
class Rollouts:
    """Flat arrays of T transitions."""

    state: np.ndarray  # (T, n)
    action: np.ndarray  # (T, m)
    next_state: np.ndarray  # (T, n)
    episode: np.ndarray  # (T,) int
    step: np.ndarray  # (T,) int, index within the episode
    mode: np.ndarray  # (T,) int, index into MODES
    robot: str = "car"

    def __len__(self) -> int:
        return len(self.state)

    def subset(self, mask: np.ndarray) -> "Rollouts":
        return Rollouts(self.state[mask], self.action[mask], self.next_state[mask],
                        self.episode[mask], self.step[mask], self.mode[mask], self.robot)

    def split_by_episode(self, holdout: float, rng: np.random.Generator):
        """(train, held_out), whole episodes on each side."""
        eps = np.unique(self.episode)
        n_hold = max(1, int(round(holdout * len(eps))))
        held = rng.choice(eps, n_hold, replace=False)
        mask = np.isin(self.episode, held)
        return self.subset(~mask), self.subset(mask)

    def save(self, path: str | Path, config: RolloutConfig | None = None) -> Path:
        path = Path(path)
        import io
        buf = io.BytesIO()
        np.savez_compressed(buf, state=self.state, action=self.action,
                            next_state=self.next_state, episode=self.episode,
                            step=self.step, mode=self.mode, robot=np.array(self.robot))
        write_atomic(path, buf.getvalue())
        write_json_atomic(path.with_suffix(".json"), {
            "robot": self.robot, "transitions": len(self), "git": git_hash(),
            "config": dataclasses.asdict(config) if config else None,
            "modes": {m: int((self.mode == i).sum()) for i, m in enumerate(MODES)}})
        return path

    @classmethod
    def load(cls, path: str | Path) -> "Rollouts":
        with np.load(path) as z:
            return cls(z["state"], z["action"], z["next_state"], z["episode"], z["step"],
                       z["mode"], str(z["robot"]))


def collect(cfg: RolloutConfig, progress: bool = True) -> Rollouts:
    rng = np.random.default_rng(cfg.seed)
    envs = {n: NavigationEnv(NavConfig(robot=cfg.robot, n_pedestrians=n,
                                       arena_half_size=cfg.arena_half_size,
                                       control_dt=cfg.control_dt,
                                       min_goal_distance=2.0, time_limit=1e9))
            for n in (0, cfg.pedestrians)}
    robot = envs[0].robot
    lo, hi = robot.action_low, robot.action_high
    span = hi - lo
    out = {k: [] for k in ("state", "action", "next_state", "episode", "step", "mode")}
    for ep in tqdm(range(cfg.episodes), desc=f"rollouts {cfg.robot}", disable=not progress):
        env = envs[cfg.pedestrians if ep % 2 else 0]
        mode = ep % len(MODES)  # with ep % 2 for the crowd: all 6 pairs every 6 episodes
        obs = env.reset(rng=rng)
        seeker = GoalSeekingController(env.robot, GoalSeekingConfig(noise=0.15), rng)
        a = rng.uniform(lo, hi)
        for t in range(cfg.steps):
            if MODES[mode] == "random":
                a = rng.uniform(lo, hi)
            elif MODES[mode] == "smooth":
                mid = 0.5 * (lo + hi)
                a = a + cfg.smooth_theta * (mid - a) + cfg.smooth_sigma * span * rng.normal(size=len(lo))
                a = np.clip(a, lo, hi)
            else:
                a = seeker(obs.ego, obs.goal)
            s = obs.ego
            obs, info = env.step(a)
            for k, v in (("state", s), ("action", a), ("next_state", obs.ego),
                         ("episode", ep), ("step", t), ("mode", mode)):
                out[k].append(v)
            if info.goal_reached:
                env.set_goal(env.draw_goal(rng, margin=1.0))
            if np.max(np.abs(obs.ego[:2])) > cfg.arena_half_size - 0.5:
                break  # keep the robot on the arena; the episode ends here
    arr = {k: np.asarray(v) for k, v in out.items()}
    return Rollouts(arr["state"], arr["action"], arr["next_state"], arr["episode"],
                    arr["step"], arr["mode"], cfg.robot)
