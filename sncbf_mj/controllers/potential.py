"""The potential field shared by S-PFM, G-PFM and S-MPC (Khatib 1986).

    U(p) = |p - goal| + eta * sum_j (1/d_j - 1/influence)^2   over obstacles with d_j < influence

p is the robot's planar position [m] and d_j its clearance to obstacle j's disc: centre
distance minus the obstacle's and the robot's radii, floored at 1 mm.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sncbf_mj.common.validation import check_real

MIN_CLEARANCE = 1e-3  # [m]


@dataclass(frozen=True)
class PotentialConfig:
    eta: float = 0.05
    """[m^3] repulsion weight."""
    influence: float = 1.5
    """[m] clearance beyond which an obstacle does not repel."""

    def __post_init__(self):
        check_real("PotentialConfig.eta", self.eta, low=0.0)
        check_real("PotentialConfig.influence", self.influence, low=0.0, low_open=True)


def potential(positions: torch.Tensor, goal: torch.Tensor, obstacles: torch.Tensor,
              obstacle_radius: float, robot_radius: float, cfg: PotentialConfig) -> torch.Tensor:
    """U at positions (N, 2) with obstacles at (P, 2); returns (N,)."""
    return torch.linalg.norm(positions - goal, dim=1) + repulsion(
        positions, obstacles, obstacle_radius, robot_radius, cfg)


def repulsion(positions: torch.Tensor, obstacles: torch.Tensor, obstacle_radius: float,
              robot_radius: float, cfg: PotentialConfig) -> torch.Tensor:
    """U's repulsive part, eta * sum_j (1/d_j - 1/influence)^2, at positions (N, 2) with
    obstacles at (P, 2); returns (N,)."""
    if not len(obstacles):
        return positions.new_zeros(len(positions))
    return repulsion_of_distance(torch.cdist(positions, obstacles), obstacle_radius,
                                 robot_radius, cfg)


def closest_approach(positions: torch.Tensor, velocities: torch.Tensor, obstacles: torch.Tensor,
                     obstacle_velocities: torch.Tensor, horizon: float) -> torch.Tensor:
    """[m] (N, P) smallest centre distance within the next `horizon` seconds when robots at
    positions (N, 2) [m] with velocities (N, 2) [m/s] and obstacles at (P, 2) with
    velocities (P, 2) all keep their velocities."""
    rel = positions[:, None, :] - obstacles[None]  # (N, P, 2)
    vel = velocities[:, None, :] - obstacle_velocities[None]
    speed2 = (vel ** 2).sum(-1).clamp_min(1e-12)
    tau = (-(rel * vel).sum(-1) / speed2).clamp(0.0, horizon)
    return torch.linalg.norm(rel + vel * tau[..., None], dim=-1)


def repulsion_of_distance(centre_distance: torch.Tensor, obstacle_radius: float,
                          robot_radius: float, cfg: PotentialConfig) -> torch.Tensor:
    """eta * sum_j (1/d_j - 1/influence)^2 from (N, P) centre distances [m]; returns (N,)."""
    d = (centre_distance - obstacle_radius - robot_radius).clamp_min(MIN_CLEARANCE)
    rep = torch.where(d < cfg.influence, (1 / d - 1 / cfg.influence) ** 2, torch.zeros_like(d))
    return cfg.eta * rep.sum(1)


def potential_gradient(p: np.ndarray, goal: np.ndarray, obstacles: np.ndarray,
                       obstacle_radius: float, robot_radius: float, cfg: PotentialConfig) -> np.ndarray:
    """(2,) dU/dp at position p (2,), obstacles (P, 2), analytically."""
    to_goal = p - goal[:2]
    grad = to_goal / max(np.linalg.norm(to_goal), 1e-9)
    if len(obstacles):
        away = p - obstacles  # (P, 2)
        centre = np.maximum(np.linalg.norm(away, axis=1), 1e-9)
        d = centre - obstacle_radius - robot_radius
        act = d < cfg.influence
        dc = np.maximum(d[act], MIN_CLEARANCE)
        # d/dp eta (1/d - 1/rho)^2 = -2 eta (1/d - 1/rho) / d^2 * (p - o) / |p - o|
        mag = -2.0 * cfg.eta * (1.0 / dc - 1.0 / cfg.influence) / dc ** 2
        grad = grad + (mag[:, None] * away[act] / centre[act, None]).sum(0)
    return grad
