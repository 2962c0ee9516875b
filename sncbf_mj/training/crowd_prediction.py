"""Data, fitting and errors of crowd next-state predictors (paper Sec. IV, Definition 1).

    states = simulate_crowd(60, steps=150, rng=rng)          # (T, N, 4), no robot
    hist, nxt = windows(states, k=8)                          # (W, N, k, 4), (W, N, 4)
    fit_predictor(model, hist, nxt, FitConfig(), gen)
    errors(model, states, k=8, starts=range(20, 140, 5))     # {1: {...}, 5: {...}}

Crowds come from the project's ORCA crowd (movers.orca) in the density study's
"crossing" arena, with no robot: each episode draws a route line as the study draws
the robot's, and pedestrians shuttle across it. A pedestrian's state is
(px, py, vx, vy) [m, m/s], recorded every control period dt after `warmup` periods, so
histories are full and the crowd is moving. The target is the next state, one period
ahead: ORCA's next velocity v', and p + v' dt.

Errors at horizon H (a rollout that feeds the predicted crowd back as history):
    max_norm    ||h_hat - G(h)||_inf over all pedestrians and coordinates at a step
                (Definition 1), averaged over start steps;
    mean_error  the per-pedestrian ||.||_inf, averaged over pedestrians and starts.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.movers.orca import CrowdConfig, OrcaCrowd
from sncbf_mj.movers.spawn import sample_separated
from sncbf_mj.scenarios.arenas import get_arena

DT = 0.1
"""[s] the control period of the navigation scenarios."""


def simulate_crowd(n: int, steps: int, rng: np.random.Generator, arena: str = "crossing",
                   warmup: int = 20, dt: float = DT) -> np.ndarray:
    """(steps, n, 4) states of an ORCA crowd of n pedestrians after `warmup` periods."""
    check_int("pedestrians", n, low=1)
    check_int("steps", steps, low=2)
    a = get_arena(arena)
    crowd = OrcaCrowd(n, a.half_size, dt, CrowdConfig(radius=a.pedestrian_radius,
                                                      goals=a.pedestrian_goals))
    half = a.route_half_size or a.half_size - 0.5
    while True:  # a route line, drawn as the density study draws the robot's
        route = rng.uniform(-half, half, size=(2, 2))
        if np.linalg.norm(route[1] - route[0]) >= a.min_goal_distance:
            break
    crowd.route = route
    xy = sample_separated(rng, n, a.half_size - a.pedestrian_radius, 2 * a.pedestrian_radius)
    crowd.reset(rng, xy)
    out = np.empty((steps, n, 4))
    for t in range(warmup + steps):
        v = crowd.step()
        if t >= warmup:
            out[t - warmup, :, :2] = crowd.position
            out[t - warmup, :, 2:] = v
    return out


def windows(states: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """Histories (W, N, k, 4) ending at t = k-1 .. T-2, and the next states (W, N, 4)."""
    t_end = np.arange(k - 1, len(states) - 1)
    hist = np.stack([states[t - k + 1:t + 1] for t in t_end]).transpose(0, 2, 1, 3)
    return hist, states[t_end + 1]


@dataclass(frozen=True)
class FitConfig:
    steps: int = 1500
    """Adam steps."""
    batch: int = 32
    """Crowds (time steps) per step."""
    lr: float = 1e-3
    huber_delta: float = 0.05
    """[m/s] Huber loss threshold: a goal switch flips a velocity in one period, which
    no history predicts; beyond delta those errors count linearly, so they do not
    drag the fit away from the predictable motion."""

    def __post_init__(self):
        check_int("FitConfig.steps", self.steps, low=0)
        check_int("FitConfig.batch", self.batch, low=1)
        check_real("FitConfig.lr", self.lr, low=0.0, low_open=True)


def fit_predictor(model: torch.nn.Module, hist: np.ndarray, nxt: np.ndarray, cfg: FitConfig,
                  gen: torch.Generator) -> list[float]:
    """Huber loss on the next velocity; returns the loss every 50 steps."""
    params = list(model.parameters())
    if not params or cfg.steps == 0:
        return []
    h = torch.as_tensor(hist, dtype=torch.float32)
    v = torch.as_tensor(nxt[..., 2:], dtype=torch.float32)
    opt = torch.optim.Adam(params, lr=cfg.lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.steps)
    curve = []
    for step in range(cfg.steps):
        idx = torch.randint(len(h), (cfg.batch,), generator=gen)
        loss = torch.nn.functional.huber_loss(model(h[idx]), v[idx], delta=cfg.huber_delta)
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        if step % 50 == 0 or step == cfg.steps - 1:
            curve.append(float(loss.detach()))
    return curve


@torch.no_grad()
def rollout(model: torch.nn.Module, states: np.ndarray, t0: int, horizon: int, k: int,
            dt: float = DT) -> np.ndarray:
    """(horizon, N, 4) predicted states after t0, feeding predictions back as history."""
    hist = torch.as_tensor(states[t0 - k + 1:t0 + 1].transpose(1, 0, 2), dtype=torch.float32)
    out = []
    for _ in range(horizon):
        v = model(hist)
        nxt = torch.cat([hist[:, -1, :2] + v * dt, v], dim=-1)
        out.append(nxt.numpy())
        hist = torch.cat([hist[:, 1:], nxt[:, None]], dim=1)
    return np.stack(out)


def errors(model: torch.nn.Module, states: np.ndarray, k: int, starts, horizons=(1, 5),
           dt: float = DT) -> dict[int, dict[str, float]]:
    """{H: {"max_norm", "mean_error"}} over the start steps (see the module docstring)."""
    starts = [t for t in starts if t - k + 1 >= 0 and t + max(horizons) < len(states)]
    if not starts:
        raise ValueError("errors: no start step leaves room for the history and the horizon")
    per_h = {hz: ([], []) for hz in horizons}
    for t in starts:
        pred = rollout(model, states, t, max(horizons), k, dt)
        for hz in horizons:
            err = np.abs(pred[hz - 1] - states[t + hz]).max(axis=-1)  # (N,) inf-norm per pedestrian
            per_h[hz][0].append(err.max())
            per_h[hz][1].append(err.mean())
    return {hz: {"max_norm": float(np.mean(a)), "mean_error": float(np.mean(b))}
            for hz, (a, b) in per_h.items()}
