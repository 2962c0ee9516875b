"""Reading and writing checkpoint payloads, with errors that name the file and the fix.

A payload is a dict with at least `format`, `robot`, `weights` (a state dict) and
`weights_sha256`, a digest of every weight tensor (name, dtype, shape, bytes) written by
`save_payload` and verified by `load_payload`: a flipped byte, a truncated tensor or a
NaN weight is refused, never loaded. Model modules (`models/dynamics_checkpoint.py`,
`models/barrier_checkpoint.py`) add and check the rest.
"""
from __future__ import annotations

import hashlib
import io
from pathlib import Path

import torch

from sncbf_mj.common.io import write_atomic

BASE_FIELDS = ("format", "robot", "weights", "weights_sha256")


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: missing, corrupt, another robot or format."""


def weights_digest(weights: dict) -> str:
    """sha256 over the state dict's names, dtypes, shapes and bytes, in name order."""
    h = hashlib.sha256()
    for name in sorted(weights):
        t = weights[name].detach().cpu().contiguous()
        h.update(f"{name}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def save_payload(path: str | Path, payload: dict) -> Path:
    """Write atomically, with the weights' digest; refuses non-finite weights."""
    _check_finite(payload["weights"], path)
    payload = {**payload, "weights_sha256": weights_digest(payload["weights"])}
    buf = io.BytesIO()
    torch.save(payload, buf)
    return write_atomic(path, buf.getvalue())


def _check_finite(weights: dict, path) -> None:
    for name, t in weights.items():
        if t.is_floating_point() and not torch.isfinite(t).all():
            raise CheckpointError(f"{path}: weight {name!r} holds NaN or inf values; the model "
                                  "diverged or the file is corrupt: retrain it")


def load_payload(path: str | Path, fmt: str, what: str, train_cmd: str,
                 robot: str | None = None, fields: tuple[str, ...] = ()) -> dict:
    """The payload at `path`, checked for format, fields, digest, finite weights and
    (when given) robot. what: e.g. "dynamics"; train_cmd: the command that makes one."""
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
    missing = [f for f in BASE_FIELDS + tuple(fields) if f not in payload]
    if missing:
        raise CheckpointError(f"{path} lacks the field(s) {missing} of a {fmt} checkpoint; "
                              f"it is damaged or from an older version: re-run `{train_cmd}`")
    if weights_digest(payload["weights"]) != payload["weights_sha256"]:
        raise CheckpointError(f"{path}: the weights do not match their stored sha256 digest "
                              f"(the file was altered or damaged); re-run `{train_cmd}`")
    _check_finite(payload["weights"], path)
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
