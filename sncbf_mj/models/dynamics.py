"""A learned one-step ego dynamics model, invariant to position and heading.

Given state x (n,) = (x, y, yaw, rest...) and action u (m,), the model sees only
(rest, u): the body-frame velocities and actuator states, never the pose. It predicts,
over one control period,
    the displacement (dx, dy) in the robot's frame at time t,
    the heading change dyaw,
    the change of `rest`,
and `predict` turns these back into a world-frame next state. Translating or rotating
the state therefore translates or rotates the prediction exactly (for point robots,
whose yaw is always 0 and whose actions are world-frame vectors, translation only).
Inputs and targets are normalised with statistics stored as buffers next to the weights.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


@dataclass(frozen=True)
class DynamicsConfig:
    hidden: int = 128
    """Width of each hidden layer."""
    layers: int = 3
    """Number of hidden layers."""


def wrap(a: torch.Tensor) -> torch.Tensor:
    return torch.remainder(a + torch.pi, 2 * torch.pi) - torch.pi


class DynamicsModel(nn.Module):
    """f(x, u) -> x' for one robot. Shapes: state (B, n), action (B, m)."""

    def __init__(self, state_dim: int, action_dim: int, config: DynamicsConfig = DynamicsConfig()):
        super().__init__()
        self.state_dim, self.action_dim, self.config = state_dim, action_dim, config
        n_in = state_dim - 3 + action_dim
        n_out = state_dim  # dx, dy, dyaw, d(rest)
        dims = [n_in] + [config.hidden] * config.layers
        mods: list[nn.Module] = []
        for a, b in zip(dims[:-1], dims[1:]):
            mods += [nn.Linear(a, b), nn.SiLU()]
        mods.append(nn.Linear(dims[-1], n_out))
        self.net = nn.Sequential(*mods)
        self.register_buffer("in_mean", torch.zeros(n_in))
        self.register_buffer("in_std", torch.ones(n_in))
        self.register_buffer("out_mean", torch.zeros(n_out))
        self.register_buffer("out_std", torch.ones(n_out))

    # -- frame change --------------------------------------------------------------
    @staticmethod
    def features(state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(B, n-3+m) pose-free inputs."""
        return torch.cat([state[..., 3:], action], dim=-1)

    @staticmethod
    def targets(state: torch.Tensor, next_state: torch.Tensor) -> torch.Tensor:
        """(B, n) body-frame displacement, heading change, change of the rest."""
        c, s = torch.cos(state[..., 2]), torch.sin(state[..., 2])
        d = next_state[..., :2] - state[..., :2]
        body = torch.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)
        dyaw = wrap(next_state[..., 2] - state[..., 2]).unsqueeze(-1)
        return torch.cat([body, dyaw, next_state[..., 3:] - state[..., 3:]], dim=-1)

    @staticmethod
    def compose(state: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
        """Inverse of `targets`: the world-frame next state."""
        c, s = torch.cos(state[..., 2]), torch.sin(state[..., 2])
        dx = c * delta[..., 0] - s * delta[..., 1]
        dy = s * delta[..., 0] + c * delta[..., 1]
        yaw = wrap(state[..., 2] + delta[..., 2])
        return torch.cat([(state[..., 0] + dx).unsqueeze(-1), (state[..., 1] + dy).unsqueeze(-1),
                          yaw.unsqueeze(-1), state[..., 3:] + delta[..., 3:]], dim=-1)

    # -- normalisation -------------------------------------------------------------
    def fit_normalisation(self, state: torch.Tensor, action: torch.Tensor,
                          next_state: torch.Tensor) -> None:
        f, t = self.features(state, action), self.targets(state, next_state)
        self.in_mean.copy_(f.mean(0))
        self.in_std.copy_(f.std(0).clamp_min(1e-6))
        self.out_mean.copy_(t.mean(0))
        self.out_std.copy_(t.std(0).clamp_min(1e-6))

    # -- forward -------------------------------------------------------------------
    def forward(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """Normalised delta (B, n); train against `normalised_targets`."""
        return self.net((self.features(state, action) - self.in_mean) / self.in_std)

    def normalised_targets(self, state: torch.Tensor, next_state: torch.Tensor) -> torch.Tensor:
        return (self.targets(state, next_state) - self.out_mean) / self.out_std

    def predict(self, state: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """(B, n) next states; `state` may be (n,) or (B, n) and broadcast over actions."""
        state = state.expand(action.shape[0], -1) if state.dim() == 1 else state
        delta = self.forward(state, action) * self.out_std + self.out_mean
        return self.compose(state, delta)

    def rollout(self, state: torch.Tensor, actions: torch.Tensor) -> torch.Tensor:
        """Open-loop: (B, n) start, (B, H, m) actions -> (B, H, n) predicted states."""
        out = []
        for h in range(actions.shape[1]):
            state = self.predict(state, actions[:, h])
            out.append(state)
        return torch.stack(out, dim=1)
