"""PPO's training throughput: environment steps per second, and where the time goes.

    python -m benchmarks.ppo_throughput [--robot car] [--pedestrians 6] [--steps 4096]
                                        [--out results/ppo_throughput.json]

Three measurements in one process, so that their ratios are comparable:
1. the env alone (GymNavigationEnv, random actions): MuJoCo + ORCA, the observation,
   the reward; per-step times and each part's share;
2. SB3's PPO on a DummyVecEnv of `--envs` envs in this process, timed by part: the
   env's step (scenario), its observation, and the rest, which is SB3 (policy
   inference, VecNormalize, the gradient updates);
3. the same PPO on a SubprocVecEnv of `--envs` workers (steps per second only), as
   `training.ppo.train_ppo` runs it.
Each line prints steps/s and shares; the JSON holds every figure.
"""
from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass

os.environ.setdefault("MUJOCO_GL", "egl")

import numpy as np  # noqa: E402

from sncbf_mj.common.cli import parse_dataclass, run_command  # noqa: E402
from sncbf_mj.common.io import git_hash, write_json_atomic  # noqa: E402
from sncbf_mj.common.paths import RESULTS_DIR  # noqa: E402
from sncbf_mj.common.validation import check_int  # noqa: E402
from sncbf_mj.scenarios.gym_env import GymNavigationEnv  # noqa: E402


@dataclass(frozen=True)
class Args:
    robot: str = "car"
    pedestrians: int = 6
    arena: str = "crossing"
    steps: int = 4096
    """Environment steps per measurement."""
    envs: int = 4
    """Environments in the vectorised runs."""
    n_steps: int = 512
    """PPO rollout length per env (training.ppo.PPOHyper.n_steps)."""
    seed: int = 0
    out: str = str(RESULTS_DIR / "ppo_throughput.json")

    def __post_init__(self):
        check_int("--steps", self.steps, low=1)
        check_int("--envs", self.envs, low=1)
        check_int("--n-steps", self.n_steps, low=1)
        if (self.envs * self.n_steps) % 256:
            raise ValueError("--envs x --n-steps must be a multiple of the batch size 256")


class Timed:
    """Wraps an env's scenario step and observation with accumulating timers."""

    def __init__(self, env: GymNavigationEnv):
        self.scenario = self.observation = 0.0
        step, obs = env.env.step, env._obs

        def timed_step(action):
            t = time.perf_counter()
            try:
                return step(action)
            finally:
                self.scenario += time.perf_counter() - t

        def timed_obs(o):
            t = time.perf_counter()
            try:
                return obs(o)
            finally:
                self.observation += time.perf_counter() - t

        env.env.step, env._obs = timed_step, timed_obs


def make_env(a: Args) -> GymNavigationEnv:
    return GymNavigationEnv(robot=a.robot, n_pedestrians=a.pedestrians, arena=a.arena)


def env_alone(a: Args) -> dict:
    env = make_env(a)
    timer = Timed(env)
    rng = np.random.default_rng(a.seed)
    env.reset(seed=a.seed)
    t = time.perf_counter()
    for i in range(a.steps):
        _, _, done, trunc, _ = env.step(rng.uniform(-1, 1, 2).astype(np.float32))
        if done or trunc:
            env.reset(seed=a.seed + i + 1)
    wall = time.perf_counter() - t
    return {"steps_per_s": a.steps / wall, "ms_per_step": 1e3 * wall / a.steps,
            "share_scenario": timer.scenario / wall, "share_observation": timer.observation / wall}


def ppo_run(a: Args, subprocess: bool) -> dict:
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.monitor import Monitor
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize
    torch.set_num_threads(1)
    timers = []

    def fn():
        env = make_env(a)
        if not subprocess:
            timers.append(Timed(env))
        return Monitor(env)
    venv = (SubprocVecEnv([fn] * a.envs, start_method="forkserver") if subprocess
            else DummyVecEnv([fn] * a.envs))
    venv.seed(a.seed)
    venv = VecNormalize(venv, clip_obs=np.inf, clip_reward=np.inf, norm_obs_keys=["ego", "goal"])
    model = PPO("MultiInputPolicy", venv, n_steps=a.n_steps, batch_size=256, seed=a.seed,
                device="cpu", policy_kwargs={"net_arch": {"pi": [256, 256], "vf": [256, 256]}})
    steps = max(a.steps, a.envs * a.n_steps)
    t = time.perf_counter()
    model.learn(total_timesteps=steps)
    wall = time.perf_counter() - t
    venv.close()
    out = {"steps": int(model.num_timesteps), "steps_per_s": model.num_timesteps / wall}
    if timers:
        scen = sum(x.scenario for x in timers)
        obs = sum(x.observation for x in timers)
        out |= {"share_scenario": scen / wall, "share_observation": obs / wall,
                "share_sb3": 1.0 - (scen + obs) / wall}
    return out


def main(argv=None) -> dict:
    a = parse_dataclass(Args, argv, __doc__)
    alone = env_alone(a)
    print(f"env alone: {alone['steps_per_s']:.0f} steps/s ({alone['ms_per_step']:.2f} ms); "
          f"scenario {alone['share_scenario']:.0%}, observation {alone['share_observation']:.0%}")
    inproc = ppo_run(a, subprocess=False)
    print(f"PPO, {a.envs} envs in-process: {inproc['steps_per_s']:.0f} steps/s; scenario "
          f"{inproc['share_scenario']:.0%}, observation {inproc['share_observation']:.0%}, "
          f"SB3 {inproc['share_sb3']:.0%}")
    sub = ppo_run(a, subprocess=True)
    print(f"PPO, {a.envs} SubprocVecEnv workers: {sub['steps_per_s']:.0f} steps/s "
          f"({sub['steps_per_s'] / inproc['steps_per_s']:.2f}x in-process)")
    result = {"args": asdict(a), "env_alone": alone,
              "ppo_in_process": inproc, "ppo_subprocess": sub,
              "subprocess_over_in_process": sub["steps_per_s"] / inproc["steps_per_s"],
              "cpus": os.cpu_count(), "git": git_hash()}
    write_json_atomic(a.out, result)
    print(f"wrote {a.out}")
    return result


if __name__ == "__main__":
    run_command(main)
