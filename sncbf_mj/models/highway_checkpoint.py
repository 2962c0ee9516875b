"""The highway SN-CBF checkpoint: the learned dynamics and the per-vehicle barrier in one
file (format FORMAT), written by training.highway_sncbf and read by the highway's
controller.

    save_highway(path, dynamics, barrier, report) -> Path
    load_highway(path) -> (DynamicsModel, SNCBF, metadata)
"""
from __future__ import annotations

from dataclasses import asdict

from sncbf_mj.common.checkpoints import load_payload, load_weights, save_payload
from sncbf_mj.models.barrier import SNCBF, BarrierTraining, SNCBFConfig
from sncbf_mj.models.dynamics import DynamicsConfig, DynamicsModel

FORMAT = "sncbf_mj.highway_sncbf/1"
TRAIN_CMD = "python -m experiments.highway --train"
STATE_DIM, INPUT_DIM = 7, 2
"""The highway car's state (robots.highway_car) and the driver's input (target lane
centre offset [m], target speed [m/s])."""


def save_highway(path, dynamics: DynamicsModel, barrier: SNCBF, report: dict):
    weights = {**{f"dynamics.{k}": v for k, v in dynamics.state_dict().items()},
               **{f"barrier.{k}": v for k, v in barrier.state_dict().items()}}
    return save_payload(path, {
        "format": FORMAT, "robot": "highway_car", "dynamics_config": asdict(dynamics.config),
        "barrier_config": asdict(barrier.config), "history_len": barrier.history_len,
        "training": asdict(barrier.trained_with), "weights": weights, "report": report})


def load_highway(path):
    """(dynamics, barrier, metadata) from a save_highway checkpoint."""
    p = load_payload(path, FORMAT, "highway SN-CBF", TRAIN_CMD, "highway_car",
                     fields=("dynamics_config", "barrier_config", "history_len", "training"))
    dynamics = DynamicsModel(STATE_DIM, INPUT_DIM, DynamicsConfig(**p["dynamics_config"]))
    barrier = SNCBF(STATE_DIM, p["history_len"], BarrierTraining(**p["training"]),
                    SNCBFConfig(**p["barrier_config"]))
    for model, prefix in ((dynamics, "dynamics."), (barrier, "barrier.")):
        part = {k[len(prefix):]: v for k, v in p["weights"].items() if k.startswith(prefix)}
        load_weights(model, {"weights": part}, path)
    return dynamics, barrier, {k: v for k, v in p.items() if k != "weights"}
