"""PPO (stable-baselines3) in the navigation scenario, and its checkpoint.

    model, report = train_ppo(PPOTrainingConfig(robot="car"), run_dir)

The policy is SB3's MultiInputPolicy on `scenarios.gym_env.GymNavigationEnv` (the fixed-
size observation of `scenarios.rl_interface`, actions in [-1, 1], the dense reward of
`scenarios.reward`). Environments run in `SubprocVecEnv` workers, each wrapped in SB3's
Monitor, whose per-episode rows (return, length, success) are the learning curve; SB3's
VecNormalize standardises the ego and goal observations and the rewards by running
statistics (no clipping). A warm-up among no pedestrians comes first (a curriculum:
`warmup_timesteps`).
The checkpoint is SB3's own zip with two extra members: `sncbf_mj.json` (the robot,
arena, observation settings and provenance that deploying it depends on) and
`observation_normalisation.json` (the observation statistics the policy was trained
with); `controllers.ppo_policy.load_ppo` reads all three.
"""
from __future__ import annotations

import io
import json
import time
import zipfile
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from sncbf_mj.common.io import git_hash, write_atomic
from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.controllers.ppo_policy import METADATA_MEMBER, NORMALISATION_MEMBER, PPO_FORMAT
from sncbf_mj.robots import NAVIGATION_ROBOTS
from sncbf_mj.scenarios.arenas import get_arena
from sncbf_mj.scenarios.gym_env import GymNavigationEnv


@dataclass(frozen=True)
class PPOHyper:
    """SB3 PPO hyperparameters (SB3's defaults except where noted)."""

    learning_rate: float = 3e-4
    n_steps: int = 512
    """Steps per env per rollout (SB3: 2048)."""
    batch_size: int = 256
    """(SB3: 64)."""
    n_epochs: int = 10
    gamma: float = 0.99
    gae_lambda: float = 0.95
    clip_range: float = 0.2
    ent_coef: float = 0.0
    hidden: tuple[int, ...] = (256, 256)
    """Policy and value MLP widths (SB3: 64, 64)."""


@dataclass(frozen=True)
class PPOTrainingConfig:
    robot: str = "car"
    arena: str = "crossing"
    pedestrians: int = 6
    timesteps: int = 2_000_000
    """Environment steps (control periods) in all, warm-up included."""
    warmup_timesteps: int = 150_000
    """A curriculum: the first steps among no pedestrians (the observation's pedestrian
    rows all padding), the rest among `pedestrians`. From scratch among 6 blind
    pedestrians the car's success stayed near 3% for 600k steps; with no pedestrians it
    reached 70% in 60k (docs/results.md). 0: no warm-up."""
    minutes: float | None = None
    """Wall-clock budget [min] for the training itself: it stops when the budget is
    spent, before `timesteps` if need be (None: no budget)."""
    envs: int = 4
    """Vectorised environments."""
    subprocess: bool = True
    """Run the environments in SubprocVecEnv workers (False: DummyVecEnv, one process)."""
    nearest: int = 6
    """RLInterface.nearest: pedestrians in the observation."""
    history: int = 4
    """RLInterface.history: past states per pedestrian."""
    sensing_radius: float | None = 5.0
    """[m] RLInterface.sensing_radius: pedestrians observed within it."""
    approach_features: bool = False
    """RLInterface.approach_features: add each observed pedestrian's constant-velocity
    closest approach (distance, closing speed, time and distance at closest approach)."""
    discomfort_distance: float = 0.0
    """[m] the reward's discomfort term: clearances inside this distance are penalised
    (scenarios.reward; CrowdNav uses 0.2 m)."""
    discomfort_weight: float = 0.0
    """[per m per period] the discomfort term's weight (0: off, the plain reward)."""
    bc_episodes: int = 0
    """Behaviour cloning first: episodes of a teacher controller (chosen by the caller,
    `train_ppo(..., demonstrations=)`) whose actions the policy's mean is fitted to
    before PPO starts (0: off, PPO from scratch). A warm start, as CrowdNav's RL
    policies start from imitation."""
    bc_epochs: int = 20
    """Passes over the demonstrations (minibatches of hyper.batch_size, Adam 1e-3)."""
    bc_log_std: float = -1.0
    """The policy's log standard deviation after cloning (SB3 starts at 0)."""
    critic_warmup_timesteps: int = 0
    """PPO steps among `pedestrians` right after cloning with the actor frozen, so that
    the value function fits the cloned policy before its advantages move the actor."""
    seed: int = 0
    hyper: PPOHyper = field(default_factory=PPOHyper)

    def __post_init__(self):
        if self.robot not in NAVIGATION_ROBOTS:
            raise ValueError(f"robot {self.robot!r} is not a robot; choose one of {sorted(NAVIGATION_ROBOTS)}")
        get_arena(self.arena)
        check_int("PPOTrainingConfig.pedestrians", self.pedestrians, low=0)
        check_int("PPOTrainingConfig.timesteps", self.timesteps, low=1)
        check_int("PPOTrainingConfig.warmup_timesteps", self.warmup_timesteps, low=0,
                  high=self.timesteps, fix="the warm-up is part of timesteps")
        check_int("PPOTrainingConfig.envs", self.envs, low=1)
        if self.minutes is not None:
            check_real("PPOTrainingConfig.minutes", self.minutes, low=0.0, low_open=True)
        check_int("PPOTrainingConfig.seed", self.seed, low=0)
        check_int("PPOTrainingConfig.bc_episodes", self.bc_episodes, low=0)
        check_int("PPOTrainingConfig.bc_epochs", self.bc_epochs, low=1)
        check_real("PPOTrainingConfig.bc_log_std", self.bc_log_std)
        check_int("PPOTrainingConfig.critic_warmup_timesteps", self.critic_warmup_timesteps, low=0,
                  high=self.timesteps - self.warmup_timesteps,
                  fix="the critic's warm-up is part of timesteps, after the warm-up")
        if self.bc_episodes and self.warmup_timesteps:
            raise ValueError("PPOTrainingConfig.bc_episodes starts from a cloned policy, so the "
                             "warm-up among no pedestrians would undo what it was shown; set "
                             "warmup_timesteps (--warmup-timesteps) to 0")
        if self.critic_warmup_timesteps and not self.bc_episodes:
            raise ValueError("PPOTrainingConfig.critic_warmup_timesteps needs a cloned actor "
                             "(bc_episodes > 0); without one, set it to 0")
        check_int("PPOHyper.batch_size", self.hyper.batch_size, low=2)
        if (self.envs * self.hyper.n_steps) % self.hyper.batch_size:
            raise ValueError(f"envs * n_steps = {self.envs * self.hyper.n_steps} must be a multiple "
                             f"of batch_size = {self.hyper.batch_size}; change one of them")
        check_real("PPOHyper.learning_rate", self.hyper.learning_rate, low=0.0, low_open=True)


def _make_env(cfg: PPOTrainingConfig, monitor_file: str | None, pedestrians: int):
    def make():
        from stable_baselines3.common.monitor import Monitor
        env = GymNavigationEnv(robot=cfg.robot, n_pedestrians=pedestrians, arena=cfg.arena,
                               nearest=cfg.nearest, history=cfg.history,
                               sensing_radius=cfg.sensing_radius,
                               discomfort_distance=cfg.discomfort_distance,
                               discomfort_weight=cfg.discomfort_weight,
                               approach_features=cfg.approach_features)
        return Monitor(env, monitor_file, info_keywords=("is_success", "collision"))
    return make


def train_ppo(cfg: PPOTrainingConfig, run_dir: Path | None = None, progress: bool = False,
              demonstrations: dict | None = None):
    """Train PPO; returns (model, report). run_dir: Monitor CSVs go there (one per env).
    demonstrations: evaluation.demonstrations.collect_demonstrations output, cloned
    before PPO when cfg.bc_episodes > 0."""
    if bool(cfg.bc_episodes) != (demonstrations is not None):
        raise ValueError("PPOTrainingConfig.bc_episodes > 0 needs demonstrations, and "
                         "demonstrations need bc_episodes > 0 (the number collected)")
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    torch.set_num_threads(1)
    h = cfg.hyper

    def vec_env(pedestrians: int, phase: str):
        files = [str(run_dir / f"monitor_{phase}_{i}") if run_dir is not None else None
                 for i in range(cfg.envs)]
        fns = [_make_env(cfg, f, pedestrians) for f in files]
        venv = (SubprocVecEnv(fns, start_method="forkserver") if cfg.subprocess and cfg.envs > 1
                else DummyVecEnv(fns))
        venv.seed(cfg.seed + {"main": 0, "warmup": 10_000, "critic": 20_000}[phase])
        # ego motion and goal standardised by running statistics; pedestrian rows stay in
        # metres and m/s (all padding during the warm-up, they have no statistics yet)
        return VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=np.inf,
                            clip_reward=np.inf, gamma=h.gamma, norm_obs_keys=["ego", "goal"])

    critic = cfg.critic_warmup_timesteps
    phases = ([("warmup", 0, cfg.warmup_timesteps)] if cfg.warmup_timesteps else []) + \
        ([("critic", cfg.pedestrians, critic)] if critic else []) + \
        [("main", cfg.pedestrians, cfg.timesteps - cfg.warmup_timesteps - critic)]
    model, cloning = None, None
    start = time.perf_counter()
    for phase, pedestrians, steps in phases:
        venv = vec_env(pedestrians, phase)
        if model is None:
            model = PPO("MultiInputPolicy", venv, learning_rate=h.learning_rate, n_steps=h.n_steps,
                        batch_size=h.batch_size, n_epochs=h.n_epochs, gamma=h.gamma,
                        gae_lambda=h.gae_lambda, clip_range=h.clip_range, ent_coef=h.ent_coef,
                        policy_kwargs={"net_arch": {"pi": list(h.hidden), "vf": list(h.hidden)}},
                        seed=cfg.seed, device="cpu", verbose=0)
            if demonstrations is not None:
                cloning = behaviour_clone(model, venv, demonstrations, cfg)
        else:  # the statistics carry over into the next phase
            previous = model.get_vec_normalize_env()
            venv.obs_rms, venv.ret_rms = previous.obs_rms, previous.ret_rms
            model.set_env(venv)
        _freeze_actor(model, phase == "critic")
        try:
            model.learn(total_timesteps=steps, progress_bar=progress, reset_num_timesteps=False,
                        callback=_budget(cfg.minutes, start))
        finally:
            _freeze_actor(model, False)
            venv.close()
    report = {"config": asdict(cfg), "wall_s": time.perf_counter() - start,
              "timesteps": int(model.num_timesteps), "git": git_hash()}
    if cloning is not None:
        report["behaviour_cloning"] = cloning
    return model, report


def _actor_parameters(model) -> list:
    p = model.policy
    return [*p.mlp_extractor.policy_net.parameters(), *p.action_net.parameters()]


def _freeze_actor(model, frozen: bool) -> None:
    for t in [*_actor_parameters(model), model.policy.log_std]:
        t.requires_grad_(not frozen)


def _fixed_statistics(samples: np.ndarray):
    """A VecNormalize RunningMeanStd of `samples` (N, ...) that later updates leave alone.
    With running statistics, the cloned policy's own first rollouts shifted the
    standardisation under it and it stopped short of goals it had reached."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    class Fixed(RunningMeanStd):
        def update(self, arr: np.ndarray) -> None:
            pass

    rms = RunningMeanStd(shape=samples.shape[1:])
    rms.update(np.asarray(samples, dtype=np.float64))
    fixed = Fixed(shape=samples.shape[1:])
    fixed.mean, fixed.var, fixed.count = rms.mean, rms.var, rms.count
    return fixed


def behaviour_clone(model, venv, demonstrations: dict, cfg: PPOTrainingConfig) -> dict:
    """Fit the policy's mean action to the demonstrations' (mean squared error in
    normalised action space), with VecNormalize's observation statistics set to the
    demonstrations' and fixed from then on; then set its log std to cfg.bc_log_std.
    Returns the per-epoch losses."""
    import torch
    keys = list(model.observation_space.spaces)
    missing = [k for k in [*keys, "action"] if k not in demonstrations]
    if missing:
        raise ValueError(f"demonstrations lack {missing}: collect them with the policy's "
                         "observation settings (nearest, history, sensing_radius, approach)")
    for k in venv.norm_obs_keys:  # fixed from here on: the clone's inputs keep their meaning
        venv.obs_rms[k] = _fixed_statistics(demonstrations[k])
    obs = venv.normalize_obs({k: demonstrations[k] for k in keys})
    obs = {k: torch.as_tensor(np.asarray(v, dtype=np.float32)) for k, v in obs.items()}
    target = torch.as_tensor(np.asarray(demonstrations["action"], dtype=np.float32))
    policy = model.policy
    opt = torch.optim.Adam(_actor_parameters(model), lr=1e-3)
    gen = torch.Generator().manual_seed(cfg.seed)
    n, b = len(target), cfg.hyper.batch_size
    losses = []
    for _ in range(cfg.bc_epochs):
        total = 0.0
        for idx in torch.randperm(n, generator=gen).split(b):
            mean = policy.get_distribution({k: v[idx] for k, v in obs.items()}).distribution.mean
            loss = torch.mean((mean - target[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += float(loss.detach()) * len(idx)
        losses.append(total / n)
    with torch.no_grad():
        policy.log_std.fill_(cfg.bc_log_std)
    outcomes = np.asarray(demonstrations.get("outcome", []))
    return {"samples": int(n), "episodes": int(len(outcomes)),
            "teacher_success": float(np.mean(outcomes == "goal")) if len(outcomes) else None,
            "loss_per_epoch": losses}


def _budget(minutes: float | None, start: float):
    """An SB3 callback that ends training once `minutes` of wall time have passed (the
    unfinished rollout is dropped)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Budget(BaseCallback):
        def _on_step(self) -> bool:
            return minutes is None or time.perf_counter() - start < 60.0 * minutes

    return Budget()


def save_ppo(path: str | Path, model, cfg: PPOTrainingConfig, report: dict) -> Path:
    """SB3's zip plus the sncbf_mj.json member, written atomically."""
    buf = io.BytesIO()
    model.save(buf)
    norm = model.get_vec_normalize_env()
    stats = ({k: {"mean": rms.mean.tolist(), "var": rms.var.tolist()}
              for k, rms in norm.obs_rms.items() if k in norm.norm_obs_keys}
             | {"epsilon": norm.epsilon} if norm is not None else None)
    meta = {"format": PPO_FORMAT, "robot": cfg.robot, "arena": cfg.arena,
            "pedestrians": cfg.pedestrians, "nearest": cfg.nearest, "history": cfg.history,
            "sensing_radius": cfg.sensing_radius, "approach_features": cfg.approach_features,
            **{k: v for k, v in report.items() if k != "config"}, "config": report["config"]}
    with zipfile.ZipFile(buf, "a") as z:
        z.writestr(METADATA_MEMBER, json.dumps(meta, indent=1, default=_plain))
        if stats is not None:
            z.writestr(NORMALISATION_MEMBER, json.dumps(stats))
    return write_atomic(path, buf.getvalue())


def _plain(x):
    if isinstance(x, (np.integer, np.floating)):
        return x.item()
    return str(x)


def read_monitor(run_dir: Path) -> list[dict]:
    """Every Monitor row of run_dir (all envs, every phase) in order of wall time: r, l, t
    (seconds since training began), is_success, collision, phase, timesteps (cumulative)."""
    rows = []
    for f in sorted(run_dir.glob("monitor_*.monitor.csv")):
        lines = f.read_text().splitlines()
        t_start = json.loads(lines[0].lstrip("#"))["t_start"]  # SB3's header comment
        header = lines[1].split(",")
        phase = f.name.split("_")[1]  # monitor_<phase>_<env>.monitor.csv
        for line in lines[2:]:
            row = dict(zip(header, (float(v) if v not in ("True", "False") else v == "True"
                                    for v in line.split(","))))
            row["t"] += t_start
            row["phase"] = phase
            rows.append(row)
    rows.sort(key=lambda r: r["t"])
    t0 = rows[0]["t"] if rows else 0.0
    steps = np.cumsum([r["l"] for r in rows])
    for r, s in zip(rows, steps):
        r["timesteps"] = int(s)
        r["t"] -= t0
    return rows
