"""SN-CBF checkpoints: weights, architecture, robot, k, training γ and sensing radius, git hash."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from sncbf_mj.common.checkpoints import CheckpointError, load_payload, load_weights, save_payload
from sncbf_mj.common.io import git_hash
from sncbf_mj.models.barrier import SNCBF, BarrierTraining, SNCBFConfig
from sncbf_mj.models.bmacbf import BMACBF, BMACBFConfig

FORMAT = "sncbf_mj.sncbf/1"
TRAIN_CMD = "python -m experiments.train_sncbf"


ARCHITECTURES = ("sncbf", "bmacbf")
"""Barrier networks a checkpoint can hold: SN-CBF (models.barrier) or B-MA-CBF
(models.bmacbf); checkpoints without the field are SN-CBFs."""


def save_sncbf(path: str | Path, model: SNCBF | BMACBF, robot: str, extra: dict | None = None) -> Path:
    return save_payload(path, {
        "format": FORMAT, "robot": robot, "state_dim": model.state_dim,
        "architecture": "bmacbf" if isinstance(model, BMACBF) else "sncbf",
        "history_len": model.history_len, "config": dataclasses.asdict(model.config),
        "training": dataclasses.asdict(model.trained_with),
        "weights": model.state_dict(), "git": git_hash(), "extra": extra or {}})


def load_sncbf(path: str | Path, robot: str | None = None,
               history_len: int | None = None) -> tuple[SNCBF, dict]:
    """(model, metadata); `robot` and `history_len`, when given, must match."""
    payload = load_payload(path, FORMAT, "SN-CBF", TRAIN_CMD, robot,
                           fields=("state_dim", "history_len", "config", "training"))
    if history_len is not None and payload["history_len"] != history_len:
        raise CheckpointError(f"{path} was trained with history length k="
                              f"{payload['history_len']}, not {history_len}; set "
                              f"NavConfig.history_len={payload['history_len']} or retrain")
    training = BarrierTraining(**payload["training"])
    arch = payload.get("architecture", "sncbf")
    if arch == "bmacbf":
        model = BMACBF(payload["state_dim"], training, BMACBFConfig(**payload["config"]))
    elif arch == "sncbf":
        model = SNCBF(payload["state_dim"], payload["history_len"], training,
                      SNCBFConfig(**payload["config"]))
    else:
        raise CheckpointError(f"{path}: unknown barrier architecture {arch!r}; this version "
                              f"reads {ARCHITECTURES}")
    load_weights(model, payload, path)
    return model, {k: v for k, v in payload.items() if k != "weights"}
