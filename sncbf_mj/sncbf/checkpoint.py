"""SN-CBF checkpoints: weights, config, robot, k, git hash, data statistics."""
from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import torch

from sncbf_mj.dynamics.checkpoint import CheckpointError
from sncbf_mj.io import git_hash, write_atomic
from sncbf_mj.sncbf.model import SNCBF, SNCBFConfig

FORMAT = "sncbf_mj.sncbf/1"


def save_sncbf(path: str | Path, model: SNCBF, robot: str, extra: dict | None = None) -> Path:
    payload = {"format": FORMAT, "robot": robot, "state_dim": model.state_dim,
               "history_len": model.history_len, "config": dataclasses.asdict(model.config),
               "weights": model.state_dict(), "git": git_hash(), "extra": extra or {}}
    buf = io.BytesIO()
    torch.save(payload, buf)
    return write_atomic(path, buf.getvalue())


def load_sncbf(path: str | Path, robot: str | None = None,
               history_len: int | None = None) -> tuple[SNCBF, dict]:
    """(model, metadata); `robot` and `history_len`, when given, must match."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no SN-CBF checkpoint at {path}; train one with "
                              f"`python -m experiments.train_sncbf --robot {robot or 'NAME'}`")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"{path} is not a readable checkpoint ({exc}); delete it and "
                              "re-run `python -m experiments.train_sncbf`") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a {FORMAT} checkpoint")
    if robot is not None and payload["robot"] != robot:
        raise CheckpointError(f"{path} holds an SN-CBF for robot {payload['robot']!r}, not "
                              f"{robot!r}; train one for {robot!r}")
    if history_len is not None and payload["history_len"] != history_len:
        raise CheckpointError(f"{path} was trained with history length k="
                              f"{payload['history_len']}, not {history_len}; set "
                              f"NavConfig.history_len={payload['history_len']} or retrain")
    model = SNCBF(payload["state_dim"], payload["history_len"], SNCBFConfig(**payload["config"]))
    try:
        model.load_state_dict(payload["weights"])
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not match the config ({exc})") from exc
    model.eval()
    return model, {k: v for k, v in payload.items() if k != "weights"}
