"""Reading and writing checkpoint payloads, with errors that name the fix.

A payload is a dict with at least `format` and `robot`; model modules
(`sncbf_mj/dynamics/checkpoint.py`, `sncbf_mj/sncbf/checkpoint.py`) build and check the rest.
"""
from __future__ import annotations

import io
from pathlib import Path

import torch

from sncbf_mj.common.io import write_atomic


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: missing, corrupt, another robot or format."""


def save_payload(path: str | Path, payload: dict) -> Path:
    buf = io.BytesIO()
    torch.save(payload, buf)
    return write_atomic(path, buf.getvalue())


def load_payload(path: str | Path, fmt: str, what: str, train_cmd: str,
                 robot: str | None = None) -> dict:
    """The payload at `path`, checked for format and (when given) robot.

    what: e.g. "dynamics"; train_cmd: the command that makes one, for the messages."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no {what} checkpoint at {path}; train one with "
                              f"`{train_cmd} --robot {robot or 'NAME'}`")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:  # torch raises several types for truncated or foreign files
        raise CheckpointError(f"{path} is not a readable checkpoint ({exc}); delete it and "
                              f"re-run `{train_cmd}`") from exc
    if not isinstance(payload, dict) or payload.get("format") != fmt:
        raise CheckpointError(f"{path} is not a {fmt} checkpoint")
    if robot is not None and payload["robot"] != robot:
        raise CheckpointError(f"{path} holds {what} weights for robot {payload['robot']!r}, not "
                              f"{robot!r}; pass the checkpoint trained for {robot!r}")
    return payload


def load_weights(model: torch.nn.Module, payload: dict, path: str | Path) -> None:
    try:
        model.load_state_dict(payload["weights"])
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not match the model config ({exc})") from exc
    model.eval()
