"""DQN (stable-baselines3) in the highway scenario (scenarios.highway_gym), and its
checkpoint: SB3's zip plus a `sncbf_mj.json` member (vehicle count, settings,
provenance, the learning curve).

Hyperparameters are highway-env's documented SB3 DQN example (its README: MlpPolicy
256-256, lr 5e-4, buffer 15k, 200 learning starts, batch 32, gamma 0.8, a target
update every 50 steps, exploration over the first 70% of training).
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
from sncbf_mj.common.validation import check_int
from sncbf_mj.scenarios.highway_gym import HighwayGymEnv

DQN_FORMAT = "sncbf_mj.highway_dqn/1"
METADATA_MEMBER = "sncbf_mj.json"


@dataclass(frozen=True)
class DQNTrainingConfig:
    vehicles: int = 6
    timesteps: int = 30_000
    """Decisions (1 s each) in all."""
    seed: int = 0
    learning_rate: float = 5e-4
    buffer_size: int = 15_000
    learning_starts: int = 200
    batch_size: int = 32
    gamma: float = 0.8
    target_update_interval: int = 50
    exploration_fraction: float = 0.7
    hidden: tuple[int, ...] = (256, 256)

    def __post_init__(self):
        check_int("DQNTrainingConfig.vehicles", self.vehicles, low=0)
        check_int("DQNTrainingConfig.timesteps", self.timesteps, low=1)
        check_int("DQNTrainingConfig.seed", self.seed, low=0)


class _Curve:
    """Per-episode return, length and collision, recorded from the env's infos."""

    def __init__(self):
        self.rows: list[dict] = []
        self._ret, self._len, self._t0, self._steps = 0.0, 0, time.perf_counter(), 0

    def callback(self):
        from stable_baselines3.common.callbacks import BaseCallback
        curve = self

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
                return True
        return CB()


def train_dqn(cfg: DQNTrainingConfig, progress: bool = False):
    """(SB3 DQN model, report with the learning curve)."""
    import torch
    from stable_baselines3 import DQN
    torch.manual_seed(cfg.seed)
    env = HighwayGymEnv(vehicles=cfg.vehicles)
    env.reset(seed=cfg.seed)
    model = DQN("MlpPolicy", env, learning_rate=cfg.learning_rate, buffer_size=cfg.buffer_size,
                learning_starts=cfg.learning_starts, batch_size=cfg.batch_size, gamma=cfg.gamma,
                train_freq=1, gradient_steps=1, target_update_interval=cfg.target_update_interval,
                exploration_fraction=cfg.exploration_fraction,
                policy_kwargs={"net_arch": list(cfg.hidden)}, seed=cfg.seed, verbose=0, device="cpu")
    curve = _Curve()
    t0 = time.perf_counter()
    model.learn(total_timesteps=cfg.timesteps, callback=curve.callback(), progress_bar=progress)
    report = {"config": asdict(cfg), "seconds": time.perf_counter() - t0, "git": git_hash(),
              "curve": curve.rows}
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
