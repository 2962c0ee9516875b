"""DQN (stable-baselines3) in the highway scenario (scenarios.highway_gym), and its
checkpoint: SB3's zip plus a `sncbf_mj.json` member (vehicle count, settings,
provenance, the learning curve).

Hyperparameters are highway-env's documented SB3 DQN example
(Farama-Foundation/HighwayEnv scripts/sb3_highway_dqn.py and docs/quickstart.md:
MlpPolicy 256-256, lr 5e-4, buffer 15k, 200 learning starts, batch 32, gamma 0.8,
train_freq 1, one gradient step, a target update every 50 steps; exploration over the
first 70% of training, from its sb3_highway_dqn notebook). A run is resumable through a
`training.resumable.RunState`.
"""
from __future__ import annotations

import io
import json
import time
import zipfile
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from sncbf_mj.common.io import git_hash, write_atomic
from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.scenarios.highway_gym import HighwayGymEnv
from sncbf_mj.training.resumable import RunState

DQN_FORMAT = "sncbf_mj.highway_dqn/1"
METADATA_MEMBER = "sncbf_mj.json"


@dataclass(frozen=True)
class DQNTrainingConfig:
    vehicles: int = 6
    timesteps: int = 200_000
    """Decisions (1 s each) in all (highway-env's example trains 20k; four times the
    50k of the first shipped DQNs, whose curves were still falling)."""
    seed: int = 0
    learning_rate: float = 5e-4
    buffer_size: int = 15_000
    learning_starts: int = 200
    batch_size: int = 32
    gamma: float = 0.8
    target_update_interval: int = 50
    exploration_fraction: float = 0.7
    """Of the run's `timesteps` (highway-env's notebook; its script keeps SB3's 0.1)."""
    hidden: tuple[int, ...] = (256, 256)
    minutes: float | None = None
    """Wall-clock budget [min] of this segment: training stops when it is spent (the
    run's state is saved, to carry on with a resume); None: no budget."""
    eval_every: int = 10_000
    """Decisions between evaluations of the greedy policy (0: none), the evaluation
    curve by which a run is judged to have flattened."""
    eval_episodes: int = 20
    """Episodes per evaluation, on reset seeds EVAL_SEED_START + i (the same each time)."""

    def __post_init__(self):
        check_int("DQNTrainingConfig.vehicles", self.vehicles, low=0)
        check_int("DQNTrainingConfig.timesteps", self.timesteps, low=1)
        check_int("DQNTrainingConfig.seed", self.seed, low=0)
        check_int("DQNTrainingConfig.eval_every", self.eval_every, low=0)
        check_int("DQNTrainingConfig.eval_episodes", self.eval_episodes, low=1)
        if self.minutes is not None:
            check_real("DQNTrainingConfig.minutes", self.minutes, low=0.0, low_open=True)


EVAL_SEED_START = 5_000_000
"""Evaluation-curve episodes reset with seeds from here, apart from every table's seeds."""
SEGMENT_SEED_STRIDE = 1_000


class _Curve:
    """Per-episode return, length and collision from the env's infos; the greedy
    evaluation every `cfg.eval_every` decisions; a save every `save_every`; the budget."""

    def __init__(self, cfg: DQNTrainingConfig, rows=(), evaluations=(), steps: int = 0,
                 commit=None, save_every: int = 0):
        self.cfg, self.rows, self.evaluations = cfg, list(rows), list(evaluations)
        self._ret, self._len, self._t0, self._steps = 0.0, 0, time.perf_counter(), steps
        self.commit, self.save_every, self._saved = commit, save_every, steps
        self.spent = False

    def callback(self):
        from stable_baselines3.common.callbacks import BaseCallback
        curve, cfg = self, self.cfg

        class CB(BaseCallback):
            def _on_step(self) -> bool:
                curve._steps += 1
                curve._ret += float(self.locals["rewards"][0])
                curve._len += 1
                if self.locals["dones"][0]:
                    info = self.locals["infos"][0]
                    curve.rows.append({"timesteps": curve._steps, "return": curve._ret,
                                       "length": curve._len, "collision": bool(info.get("collision")),
                                       "seconds": time.perf_counter() - curve._t0})
                    curve._ret, curve._len = 0.0, 0
                if cfg.eval_every and curve._steps % cfg.eval_every == 0:
                    curve.evaluations.append({"timesteps": curve._steps,
                                              **evaluate_greedy(self.model, cfg)})
                if curve.commit is not None and curve._steps - curve._saved >= curve.save_every:
                    curve.commit()
                    curve._saved = curve._steps
                curve.spent = (cfg.minutes is not None
                               and time.perf_counter() - curve._t0 >= 60.0 * cfg.minutes)
                return not curve.spent
        return CB()


def evaluate_greedy(model, cfg: DQNTrainingConfig) -> dict:
    """The deterministic policy on cfg.eval_episodes fixed episodes: collision rate, mean
    return and mean distance [m]."""
    env = HighwayGymEnv(vehicles=cfg.vehicles)
    collisions, returns = [], []
    for i in range(cfg.eval_episodes):
        obs, _ = env.reset(seed=EVAL_SEED_START + i)
        done = truncated = False
        total, info = 0.0, {}
        while not (done or truncated):
            action, _ = model.predict(obs, deterministic=True)
            obs, r, done, truncated, info = env.step(int(action))
            total += r
        collisions.append(bool(info.get("collision")))
        returns.append(total)
    return {"collision_rate": float(np.mean(collisions)), "mean_return": float(np.mean(returns))}


def train_dqn(cfg: DQNTrainingConfig, progress: bool = False, state: RunState | None = None,
              save_every: int = 5_000):
    """(SB3 DQN model, report with the learning and evaluation curves). state: a RunState
    saved into every `save_every` decisions and at the end (model with its optimiser,
    replay buffer, curves, step counter); if it holds a run, training carries on from it
    to cfg.timesteps."""
    import torch
    from stable_baselines3 import DQN
    check_int("save_every", save_every, low=1)
    torch.set_num_threads(1)  # one core per run: intra-op threads beside the physics
    # made each decision about 3x slower on 2 shared cores
    saved = state.load() if state is not None else None
    segment = saved["segment"] + 1 if saved is not None else 0
    env = HighwayGymEnv(vehicles=cfg.vehicles)
    if saved is None:
        torch.manual_seed(cfg.seed)
        env.reset(seed=cfg.seed)
        model = DQN("MlpPolicy", env, learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size,
                    learning_starts=cfg.learning_starts, batch_size=cfg.batch_size, gamma=cfg.gamma,
                    train_freq=1, gradient_steps=1, target_update_interval=cfg.target_update_interval,
                    exploration_fraction=cfg.exploration_fraction,
                    policy_kwargs={"net_arch": list(cfg.hidden)}, seed=cfg.seed, verbose=0,
                    device="cpu")
        curve = _Curve(cfg)
    else:
        model = DQN.load(io.BytesIO(state.member("model.zip")), env=env, device="cpu")
        model.load_replay_buffer(io.BytesIO(state.member("replay_buffer.pkl")))
        model.set_random_seed(cfg.seed + SEGMENT_SEED_STRIDE * segment)
        curve = _Curve(cfg, saved["curve"], saved["evaluations"], saved["timesteps"])
    wall_before = saved["wall_s"] if saved is not None else 0.0
    t0 = time.perf_counter()

    def commit() -> None:
        if state is None:
            return
        buf, rb = io.BytesIO(), io.BytesIO()
        model.save(buf)
        model.save_replay_buffer(rb)
        state.commit({"model.zip": buf.getvalue(), "replay_buffer.pkl": rb.getvalue()},
                     {"config": asdict(cfg), "timesteps": int(model.num_timesteps),
                      "segment": segment, "wall_s": wall_before + time.perf_counter() - t0,
                      "curve": curve.rows, "evaluations": curve.evaluations,
                      "git": git_hash()}, [])

    curve.commit, curve.save_every, curve._saved = commit, save_every, int(model.num_timesteps)
    left = cfg.timesteps - int(model.num_timesteps)
    if left > 0:
        model.learn(total_timesteps=left, callback=curve.callback(), progress_bar=progress,
                    reset_num_timesteps=saved is None)
        commit()
    report = {"config": asdict(cfg), "seconds": wall_before + time.perf_counter() - t0,
              "git": git_hash(), "timesteps": int(model.num_timesteps),
              "segments": segment + 1, "complete": bool(model.num_timesteps >= cfg.timesteps),
              "curve": curve.rows, "evaluations": curve.evaluations}
    return model, report


def save_dqn(path: str | Path, model, report: dict) -> Path:
    buf = io.BytesIO()
    model.save(buf)
    meta = {"format": DQN_FORMAT, **report}
    with zipfile.ZipFile(buf, "a") as z:
        z.writestr(METADATA_MEMBER, json.dumps(meta, indent=1, default=_plain))
    return write_atomic(path, buf.getvalue())


def read_dqn_metadata(path: str | Path) -> dict:
    with zipfile.ZipFile(path) as z:
        meta = json.loads(z.read(METADATA_MEMBER))
    if meta.get("format") != DQN_FORMAT:
        raise ValueError(f"{path} is not a highway DQN checkpoint (format {meta.get('format')!r})")
    return meta


def _plain(x):
    if isinstance(x, (np.integer, np.floating)):
        return x.item()
    return str(x)
