"""Saving and loading dynamics checkpoints, with validation that names the fix."""
from __future__ import annotations

import dataclasses
from pathlib import Path

from sncbf_mj.common.checkpoints import CheckpointError, load_payload, load_weights, save_payload
from sncbf_mj.models.dynamics import DynamicsConfig, DynamicsModel
from sncbf_mj.common.io import git_hash
from sncbf_mj.robots import make_robot

__all__ = ["CheckpointError", "save_dynamics", "load_dynamics"]

FORMAT = "sncbf_mj.dynamics/1"
DEFAULT_CONTROL_DT = 0.1
"""[s] the control period of checkpoints that predate recording it."""


def save_dynamics(path: str | Path, model: DynamicsModel, robot: str, extra: dict | None = None) -> Path:
    r = make_robot(robot)
    return save_payload(path, {
        "format": FORMAT, "robot": robot, "state_names": list(r.state_names),
        "action_names": list(r.action_names), "model_config": dataclasses.asdict(model.config),
        "state_dim": model.state_dim, "action_dim": model.action_dim,
        "weights": model.state_dict(), "git": git_hash(), "extra": extra or {},
    })


def load_dynamics(path: str | Path, robot: str | None = None) -> tuple[DynamicsModel, dict]:
    """(model, metadata). With `robot`, the checkpoint must be for that robot."""
    payload = load_payload(path, FORMAT, "dynamics", "python -m experiments.fit_dynamics", robot,
                           fields=("state_names", "action_names", "model_config", "state_dim",
                                   "action_dim"))
    r = make_robot(payload["robot"])
    if list(r.state_names) != payload["state_names"] or list(r.action_names) != payload["action_names"]:
        raise CheckpointError(f"{path} was trained for another state/action layout of "
                              f"{payload['robot']!r}; retrain it")
    model = DynamicsModel(payload["state_dim"], payload["action_dim"],
                          DynamicsConfig(**payload["model_config"]))
    load_weights(model, payload, path)
    model.control_dt = float(payload["extra"].get("rollouts", {}).get("control_dt", DEFAULT_CONTROL_DT))
    return model, {k: v for k, v in payload.items() if k != "weights"}
