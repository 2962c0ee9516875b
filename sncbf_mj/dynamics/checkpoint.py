"""Saving and loading dynamics checkpoints, with validation that names the fix."""
from __future__ import annotations

import dataclasses
import io
from pathlib import Path

import torch

from sncbf_mj.dynamics.model import DynamicsConfig, DynamicsModel
from sncbf_mj.io import git_hash, write_atomic
from sncbf_mj.robots import make_robot

FORMAT = "sncbf_mj.dynamics/1"


class CheckpointError(ValueError):
    """A checkpoint that cannot be used: corrupt, another robot, another format."""


def save_dynamics(path: str | Path, model: DynamicsModel, robot: str, extra: dict | None = None) -> Path:
    r = make_robot(robot)
    payload = {
        "format": FORMAT, "robot": robot, "state_names": list(r.state_names),
        "action_names": list(r.action_names), "model_config": dataclasses.asdict(model.config),
        "state_dim": model.state_dim, "action_dim": model.action_dim,
        "weights": model.state_dict(), "git": git_hash(), "extra": extra or {},
    }
    buf = io.BytesIO()
    torch.save(payload, buf)
    return write_atomic(path, buf.getvalue())


def load_dynamics(path: str | Path, robot: str | None = None) -> tuple[DynamicsModel, dict]:
    """(model, metadata). With `robot`, the checkpoint must be for that robot."""
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no dynamics checkpoint at {path}; train one with "
                              f"`python -m experiments.fit_dynamics --robot {robot or 'NAME'}`")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise CheckpointError(f"{path} is not a readable checkpoint ({exc}); delete it and "
                              "re-run `python -m experiments.fit_dynamics`") from exc
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not a {FORMAT} checkpoint")
    if robot is not None and payload["robot"] != robot:
        raise CheckpointError(f"{path} holds dynamics for robot {payload['robot']!r}, not "
                              f"{robot!r}; pass the checkpoint trained for {robot!r}")
    r = make_robot(payload["robot"])
    if list(r.state_names) != payload["state_names"] or list(r.action_names) != payload["action_names"]:
        raise CheckpointError(f"{path} was trained for another state/action layout of "
                              f"{payload['robot']!r}; retrain it")
    model = DynamicsModel(payload["state_dim"], payload["action_dim"],
                          DynamicsConfig(**payload["model_config"]))
    try:
        model.load_state_dict(payload["weights"])
    except RuntimeError as exc:
        raise CheckpointError(f"{path}: weights do not match the model config ({exc})") from exc
    model.eval()
    return model, {k: v for k, v in payload.items() if k != "weights"}
