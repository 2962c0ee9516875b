"""Open-loop accuracy of a dynamics model on held-out rollouts."""
from __future__ import annotations

import numpy as np
import torch

from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.training.rollouts import Rollouts


def speed_of(states: np.ndarray) -> np.ndarray:
    """Planar speed [m/s]: |(state[3], state[4])| for every robot layout here."""
    return np.hypot(states[..., 3], states[..., 4])


def segments(r: Rollouts, horizon: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Every window of `horizon` consecutive steps inside one episode.

    Returns start states (S, n), actions (S, H, m) and true states (S, H, n)."""
    starts = []
    for t in range(len(r) - horizon + 1):
        if r.episode[t] == r.episode[t + horizon - 1] and r.step[t + horizon - 1] - r.step[t] == horizon - 1:
            starts.append(t)
    idx = np.asarray(starts, dtype=int)[:, None] + np.arange(horizon)
    return r.state[idx[:, 0]], r.action[idx], r.next_state[idx]


def open_loop_errors(model: DynamicsModel, r: Rollouts, horizon: int) -> dict[str, np.ndarray]:
    """Errors at the last step of each `horizon`-step open-loop rollout."""
    s0, acts, truth = segments(r, horizon)
    with torch.no_grad():
        pred = model.rollout(torch.as_tensor(s0, dtype=torch.float32),
                             torch.as_tensor(acts, dtype=torch.float32)).double().numpy()
    p, t = pred[:, -1], truth[:, -1]
    dyaw = (p[:, 2] - t[:, 2] + np.pi) % (2 * np.pi) - np.pi
    return {"position_m": np.linalg.norm(p[:, :2] - t[:, :2], axis=1),
            "heading_rad": np.abs(dyaw),
            "speed_mps": np.abs(speed_of(p) - speed_of(t)),
            "pred": pred, "truth": truth, "start": s0}


def constant_velocity_position_error(r: Rollouts, horizon: int, dt: float) -> np.ndarray:
    """Baseline: hold the start velocity (world frame) for `horizon` steps."""
    s0, _, truth = segments(r, horizon)
    c, s = np.cos(s0[:, 2]), np.sin(s0[:, 2])
    vx = c * s0[:, 3] - s * s0[:, 4]  # state[3:5] is body-frame (world-frame for points)
    vy = s * s0[:, 3] + c * s0[:, 4]
    pred = s0[:, :2] + horizon * dt * np.stack([vx, vy], 1)
    return np.linalg.norm(pred - truth[:, -1, :2], axis=1)


def summary(model: DynamicsModel, r: Rollouts) -> list[dict]:
    rows = []
    for h in (1, 10):
        e = open_loop_errors(model, r, h)
        rows.append({"horizon_steps": h, **{
            f"{k}_{stat}": float(f(e[k])) for k in ("position_m", "heading_rad", "speed_mps")
            for stat, f in (("median", np.median), ("p90", lambda x: np.percentile(x, 90)))}})
    return rows
