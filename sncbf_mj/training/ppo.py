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
from sncbf_mj.training.resumable import RunState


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
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    linear_lr_decay: bool = False
    """Decay the learning rate linearly from learning_rate at step 0 to 0 at the run's
    `timesteps` (warm-up included)."""
    hidden: tuple[int, ...] = (256, 256)
    """Policy and value MLP widths (SB3: 64, 64)."""


class RunLinearSchedule:
    """SB3 learning-rate schedule for one learn() call that ends at step `end`: the rate
    falls linearly over the whole run, lr0 * (1 - n / total) at step n. SB3 hands a
    schedule progress_remaining = 1 - n / end, so n = (1 - progress_remaining) * end."""

    def __init__(self, lr0: float, end: int, total: int):
        self.lr0, self.end, self.total = lr0, end, total

    def __call__(self, progress_remaining: float) -> float:
        n = (1.0 - progress_remaining) * self.end
        return self.lr0 * max(0.0, 1.0 - n / self.total)


@dataclass(frozen=True)
class PPOTrainingConfig:
    robot: str = "car"
    arena: str = "crossing"
    pedestrians: int = 6
    timesteps: int = 2_000_000
    """Environment steps (control periods) in all, warm-up included."""
    warmup_timesteps: int = 150_000
    """A curriculum: the first steps among no pedestrians (the observation's pedestrian
    rows all padding), the rest among `pedestrians`. Without it the car's training
    success among 6 blind pedestrians stays lower over a 450k-step budget (docs/ppo.md,
    the observation choice). 0: no warm-up."""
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


CROWDNAV_PPO = {
    "envs": 12, "subprocess": False, "discomfort_distance": 0.25, "discomfort_weight": 1.0,
    "hyper": PPOHyper(learning_rate=4e-5, n_steps=30, batch_size=180, n_epochs=5,
                      gamma=0.99, gae_lambda=0.95, clip_range=0.2, ent_coef=0.0, vf_coef=0.5,
                      max_grad_norm=0.5, linear_lr_decay=True)}
"""PPO settings of the reference crowd-navigation PPO, CrowdNav_DSRNN's unicycle model
(Shuijing725/CrowdNav_DSRNN, crowd_nav/configs/config.py and
data/example_model_unicycle/configs/config.py; CrowdNav++'s arguments.py has the same
PPO values with 16 processes): 12 processes x 30 forward steps per update, 2 minibatches
(SB3 batch_size 12 x 30 / 2 = 180), 5 epochs, lr 4e-5 decayed linearly (unicycle), clip
0.2, value coefficient 0.5, entropy 0, gamma 0.99, GAE lambda 0.95, gradient norm 0.5;
its discomfort penalty (dmin - 0.25 m) x 10 x time_step per step is weight 1.0 per m per
0.1 s period here. Differences: an MLP over this project's observation instead of its
recurrent graph network (SB3's minibatches are shuffled samples, not sequences), and
the 12 envs run in one process (benchmarks.ppo_throughput: on 2 cores, SubprocVecEnv
workers were slower than stepping in-process)."""

PRESETS = {"crowdnav_dsrnn": CROWDNAV_PPO}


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


PHASE_SEED_OFFSET = {"main": 0, "warmup": 10_000, "critic": 20_000}
SEGMENT_SEED_STRIDE = 1_000
"""A resumed segment k seeds its environments and torch with seed + offset + 1000 k, so
that it draws new episodes rather than replaying the first segment's."""


def phase_plan(cfg: PPOTrainingConfig) -> list[tuple[str, int, int]]:
    """[(phase, pedestrians, cumulative timesteps at its end)] in training order."""
    plan, end = [], 0
    for phase, pedestrians, steps in (("warmup", 0, cfg.warmup_timesteps),
                                      ("critic", cfg.pedestrians, cfg.critic_warmup_timesteps),
                                      ("main", cfg.pedestrians, cfg.timesteps
                                       - cfg.warmup_timesteps - cfg.critic_warmup_timesteps)):
        if steps:
            end += steps
            plan.append((phase, pedestrians, end))
    return plan


def train_ppo(cfg: PPOTrainingConfig, run_dir: Path | None = None, progress: bool = False,
              demonstrations: dict | None = None, state: RunState | None = None,
              save_every: int = 100_000):
    """Train PPO; returns (model, report). run_dir: Monitor CSVs go there (one per env and
    phase). demonstrations: evaluation.demonstrations.collect_demonstrations output,
    cloned before PPO when cfg.bc_episodes > 0.
    state: a RunState to save into every `save_every` steps, at each phase's end and at
    the end; if it holds a run, training carries on from it (its model, optimiser,
    VecNormalize statistics and step counter) to cfg.timesteps, and the Monitor CSVs go
    into its folder (run_dir is then unused)."""
    saved = state.load() if state is not None else None
    if saved is None and bool(cfg.bc_episodes) != (demonstrations is not None):
        raise ValueError("PPOTrainingConfig.bc_episodes > 0 needs demonstrations, and "
                         "demonstrations need bc_episodes > 0 (the number collected)")
    check_int("save_every", save_every, low=1)
    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv, SubprocVecEnv, VecNormalize

    torch.set_num_threads(1)
    h = cfg.hyper
    segment = saved["segment"] + 1 if saved is not None else 0
    log_dir = state.folder if state is not None else run_dir
    logs: list[str] = [] if saved is None else list(saved["logs"])

    def vec_env(pedestrians: int, phase: str, monitor: bool = True):
        names = [f"monitor_{phase}_{segment}_{i}" for i in range(cfg.envs)]
        files = [str(log_dir / n) if log_dir is not None and monitor else None for n in names]
        if monitor:
            logs.extend(n + ".monitor.csv" for n in names)
        fns = [_make_env(cfg, f, pedestrians) for f in files]
        venv = (SubprocVecEnv(fns, start_method="forkserver") if cfg.subprocess and cfg.envs > 1
                else DummyVecEnv(fns))
        venv.seed(cfg.seed + PHASE_SEED_OFFSET[phase] + SEGMENT_SEED_STRIDE * segment)
        # ego motion and goal standardised by running statistics; pedestrian rows stay in
        # metres and m/s (all padding during the warm-up, they have no statistics yet)
        return VecNormalize(venv, norm_obs=True, norm_reward=True, clip_obs=np.inf,
                            clip_reward=np.inf, gamma=h.gamma, norm_obs_keys=["ego", "goal"])

    model, cloning = None, (saved or {}).get("behaviour_cloning")
    wall_before = saved["wall_s"] if saved is not None else 0.0
    start = time.perf_counter()

    def commit() -> None:
        if state is None:
            return
        buf = io.BytesIO()
        model.save(buf)
        norm = json.dumps(normalisation_state(model.get_vec_normalize_env())).encode()
        state.commit({"model.zip": buf.getvalue(), "normalisation.json": norm},
                     {"config": asdict(cfg), "timesteps": int(model.num_timesteps),
                      "segment": segment, "wall_s": wall_before + time.perf_counter() - start,
                      "logs": logs, "behaviour_cloning": cloning, "git": git_hash()}, logs)

    done = saved["timesteps"] if saved is not None else 0
    for phase, pedestrians, end in phase_plan(cfg):
        if done >= end:
            continue
        venv = vec_env(pedestrians, phase)
        if model is None and saved is not None:
            model = PPO.load(io.BytesIO(state.member("model.zip")), env=venv, device="cpu")
            model.set_random_seed(cfg.seed + SEGMENT_SEED_STRIDE * segment)
            restore_normalisation(venv, json.loads(state.member("normalisation.json")))
        elif model is None:
            model = PPO("MultiInputPolicy", venv, learning_rate=h.learning_rate, n_steps=h.n_steps,
                        batch_size=h.batch_size, n_epochs=h.n_epochs, gamma=h.gamma,
                        gae_lambda=h.gae_lambda, clip_range=h.clip_range, ent_coef=h.ent_coef,
                        vf_coef=h.vf_coef, max_grad_norm=h.max_grad_norm,
                        policy_kwargs={"net_arch": {"pi": list(h.hidden), "vf": list(h.hidden)}},
                        seed=cfg.seed, device="cpu", verbose=0)
            if demonstrations is not None:
                cloning = behaviour_clone(model, venv, demonstrations, cfg)
        else:  # the statistics carry over into the next phase
            previous = model.get_vec_normalize_env()
            venv.obs_rms, venv.ret_rms = previous.obs_rms, previous.ret_rms
            model.set_env(venv)
        _freeze_actor(model, phase == "critic")
        if h.linear_lr_decay:
            model.lr_schedule = RunLinearSchedule(h.learning_rate, end, cfg.timesteps)
        budget = _budget(cfg.minutes, start)
        try:
            model.learn(total_timesteps=end - model.num_timesteps, progress_bar=progress,
                        reset_num_timesteps=False,
                        callback=[budget, _saver(commit, save_every, model.num_timesteps)])
        finally:
            _freeze_actor(model, False)
            venv.close()
        done = model.num_timesteps
        commit()
        if budget.spent:
            break
    if model is None:  # nothing left to train: the saved run had reached cfg.timesteps
        model = PPO.load(io.BytesIO(state.member("model.zip")), device="cpu")
        venv = vec_env(cfg.pedestrians, "main", monitor=False)
        restore_normalisation(venv, json.loads(state.member("normalisation.json")))
        model.set_env(venv)
        venv.close()
    report = {"config": asdict(cfg), "wall_s": wall_before + time.perf_counter() - start,
              "timesteps": int(model.num_timesteps), "segments": segment + 1,
              "complete": bool(model.num_timesteps >= cfg.timesteps), "git": git_hash()}
    if cloning is not None:
        report["behaviour_cloning"] = cloning
    return model, report


def _actor_parameters(model) -> list:
    p = model.policy
    return [*p.mlp_extractor.policy_net.parameters(), *p.action_net.parameters()]


def _freeze_actor(model, frozen: bool) -> None:
    for t in [*_actor_parameters(model), model.policy.log_std]:
        t.requires_grad_(not frozen)


def _fixed_statistics(samples: np.ndarray | None, mean=None, var=None, count=None):
    """A VecNormalize RunningMeanStd of `samples` (N, ...) (or of the given mean, var and
    count) that later updates leave alone. With running statistics, the cloned policy's
    own first rollouts shifted the standardisation under it and it stopped short of
    goals it had reached."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    class Fixed(RunningMeanStd):
        def update(self, arr: np.ndarray) -> None:
            pass

    if samples is not None:
        rms = RunningMeanStd(shape=samples.shape[1:])
        rms.update(np.asarray(samples, dtype=np.float64))
        mean, var, count = rms.mean, rms.var, rms.count
    fixed = Fixed(shape=np.shape(mean))
    fixed.mean, fixed.var, fixed.count = mean, var, count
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
    unfinished rollout is dropped); `.spent` says whether it did."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Budget(BaseCallback):
        spent = False

        def _on_step(self) -> bool:
            self.spent = minutes is not None and time.perf_counter() - start >= 60.0 * minutes
            return not self.spent

    return Budget()


def _saver(commit, every: int, since: int):
    """An SB3 callback that calls commit() after the first rollout that ends `every`
    steps or more after the last save (a rollout's end: the workers are idle and every
    finished episode is in the Monitor files)."""
    from stable_baselines3.common.callbacks import BaseCallback

    class Saver(BaseCallback):
        last = since

        def _on_step(self) -> bool:
            return True

        def _on_rollout_end(self) -> None:
            if self.model.num_timesteps - self.last >= every:
                commit()
                self.last = self.model.num_timesteps

    return Saver()


def normalisation_state(norm) -> dict:
    """VecNormalize's running statistics as plain lists (fixed ones marked)."""
    def rms(r):
        return {"mean": np.asarray(r.mean).tolist(), "var": np.asarray(r.var).tolist(),
                "count": float(r.count), "fixed": type(r).__name__ == "Fixed"}
    return {"obs": {k: rms(r) for k, r in norm.obs_rms.items()}, "ret": rms(norm.ret_rms)}


def restore_normalisation(norm, saved: dict) -> None:
    """Set VecNormalize's statistics from normalisation_state's output."""
    from stable_baselines3.common.running_mean_std import RunningMeanStd

    def rms(d):
        mean, var = np.asarray(d["mean"], np.float64), np.asarray(d["var"], np.float64)
        if d["fixed"]:
            return _fixed_statistics(None, mean, var, d["count"])
        r = RunningMeanStd(shape=mean.shape)
        r.mean, r.var, r.count = mean, var, d["count"]
        return r
    norm.obs_rms = {k: rms(d) for k, d in saved["obs"].items()}
    norm.ret_rms = rms(saved["ret"])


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
