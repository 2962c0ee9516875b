"""Drive the car through an ORCA crowd with the goal-seeking controller; write an mp4.

    python -m experiments.crowd_demo [--seed 0] [--pedestrians 20] [--seconds 20]

The car heads for a goal, gets a new one when it arrives, and ignores pedestrians;
the pedestrians ignore it too (CrowdConfig.sees_robot=False), so the video shows
real MuJoCo contacts, which are counted and printed.
"""
from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

import sncbf_mj  # noqa: F401  (chooses the GL backend before mujoco is imported)
from sncbf_mj.controllers.nominal import GoalSeekingController
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import VIDEOS_DIR
from sncbf_mj.render.video import EpisodeVideo


@dataclass(frozen=True)
class DemoConfig:
    seed: int = 0
    """Seed of the episode (start, goals, crowd)."""
    pedestrians: int = 20
    seconds: float = 20.0
    """[s] simulated duration."""
    arena_half_size: float = 5.0
    """[m]"""
    width: int = 640
    height: int = 480
    video: str = "crowd_demo.mp4"
    """File name under videos/."""

    def __post_init__(self):
        check_int("--seed", self.seed, low=0)
        check_int("--pedestrians", self.pedestrians, low=0)
        check_real("--seconds", self.seconds, low=0.0, low_open=True)
        check_real("--arena-half-size", self.arena_half_size, low=1.0)
        check_int("--width", self.width, low=16)
        check_int("--height", self.height, low=16)

def main(cfg: DemoConfig) -> dict:
    nav = NavConfig(n_pedestrians=cfg.pedestrians, arena_half_size=cfg.arena_half_size,
                    time_limit=cfg.seconds)
    env = NavigationEnv(nav)
    rng = np.random.default_rng(cfg.seed)
    obs = env.reset(rng=rng)
    controller = GoalSeekingController(env.robot)
    video = EpisodeVideo(env.model, VIDEOS_DIR / cfg.video, cfg.width, cfg.height,
                         fps=1.0 / nav.control_dt)
    n_steps = int(round(cfg.seconds / nav.control_dt))
    collisions, goals, min_dist = [], 0, np.inf
    t0 = time.perf_counter()
    for _ in tqdm(range(n_steps), desc="crowd demo", unit="step"):
        obs, info = env.step(controller(obs.ego, obs.goal))
        video.capture(env.data, obs.ego[:2], obs.goal)
        collisions += [(c.time, c.pedestrian) for c in info.contacts]
        min_dist = min(min_dist, info.min_distance)
        if info.goal_reached:
            goals += 1
            env.set_goal(env.draw_goal(rng, margin=1.0))
    path = video.close()
    steps_hit = len({round(t / nav.control_dt) for t, _ in collisions})
    summary = {
        "video": str(path), "seed": cfg.seed, "pedestrians": cfg.pedestrians,
        "simulated_s": n_steps * nav.control_dt, "wall_s": time.perf_counter() - t0,
        "goals_reached": goals, "collision_contacts": len(collisions),
        "pedestrians_hit": sorted({p for _, p in collisions}),
        "control_steps_in_collision": steps_hit, "min_distance_m": float(min_dist),
        "config": dataclasses.asdict(cfg), "git": git_hash(),
    }
    write_json_atomic(path.with_suffix(".json"), summary)
    print(json.dumps({k: v for k, v in summary.items() if k != "config"}, indent=2))
    return summary


def parse_args(argv=None) -> DemoConfig:
    return parse_dataclass(DemoConfig, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())