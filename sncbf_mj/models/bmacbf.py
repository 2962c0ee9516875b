"""B-MA-CBF: the paper's "black-box multi-agent CBF", a model-free adaptation of MACBF
(Qin et al., ICLR 2021), with SNCBF's interface.

    B(x, N) = head([MLP(x), max_j phi(s_j)])

x is the ego state; N the current states of the k nearest obstacles within the
sensing radius (MACBF uses k = 12), each s_j = (px, py, vx, vy) in the world frame.
Each neighbour goes through phi (a per-neighbour MLP) on its position relative to the
reference pose and its velocity rotated into it, then an elementwise max over the
neighbours, then the head. There is no sequence model: it sees only current relative
positions and velocities, which is what the paper contrasts with SN-CBF.

Inputs (batched): x (B, n); h (B, K, 4) a neighbour set, padded with `far_away`
dummies (positions PAD_DISTANCE metres out), which are masked: any neighbour farther
than `cutoff` from the reference is left out of the max, so padding changes nothing.
One value per robot state and set, so the controller aggregates a single factor
(sncbf_mj.controllers.base.aggregated_barrier). The factored head (encode_ego +
encode_history -> head_from) is SNCBF's, so training, refinement and the controller
call it the same way.

What differs from the released MACBF code: MACBF's barrier network is pairwise (one h
per neighbour, the minimum taken by the controller) and it puts the max pooling in its
controller network; it trains with known dynamics through its own differentiable
controller. Here the max pooling is in the barrier (one value per state, as the paper
describes), the controller is SN-CBF's sampling controller with the learned dynamics,
and training uses SN-CBF's data, hinge losses and MuJoCo-checked refinement.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from sncbf_mj.common.validation import check_int
from sncbf_mj.models.barrier import BarrierTraining, history_in_frame, relative_pose

PAD_DISTANCE = 1000.0
"""[m] where padding neighbours sit."""


@dataclass(frozen=True)
class BMACBFConfig:
    neighbours: int = 12
    """k: nearest obstacles within the sensing radius in a set (MACBF's 12)."""
    ego_width: int = 64
    """Width of the ego MLP (2 layers)."""
    set_width: int = 64
    """Width of the per-neighbour MLP (2 layers) and of the pooled code."""
    head_width: int = 64
    """Width of the head MLP (2 hidden layers)."""

    def __post_init__(self):
        for name in ("neighbours", "ego_width", "set_width", "head_width"):
            check_int(f"BMACBFConfig.{name}", getattr(self, name), low=1)


def neighbour_set(states: np.ndarray, centre: np.ndarray, radius: float, k: int) -> np.ndarray:
    """(k, 4): the k obstacles nearest `centre` (2,) among `states` (N, 4) world frame,
    within `radius` [m], nearest first, padded with dummies PAD_DISTANCE metres away."""
    out = np.zeros((k, 4))
    out[:, 0] = centre[0] + PAD_DISTANCE
    out[:, 1] = centre[1]
    if len(states):
        d2 = np.sum((states[:, :2] - centre[:2]) ** 2, axis=1)
        near = np.flatnonzero(d2 <= radius ** 2)
        near = near[np.argsort(d2[near], kind="stable")][:k]
        out[:len(near)] = states[near]
    return out


class BMACBF(nn.Module):
    """B(x, N) for one robot type; see the module docstring for shapes."""

    pooled = True
    """One value per robot state and neighbour set (not one per obstacle)."""

    def __init__(self, state_dim: int, trained_with: BarrierTraining,
                 config: BMACBFConfig = BMACBFConfig()):
        super().__init__()
        self.state_dim, self.config, self.trained_with = state_dim, config, trained_with
        self.history_len = 1  # current states only
        ego_in = 4 + state_dim - 3
        self.ego = nn.Sequential(nn.Linear(ego_in, config.ego_width), nn.Tanh(),
                                 nn.Linear(config.ego_width, config.ego_width), nn.Tanh())
        self.phi = nn.Sequential(nn.Linear(4, config.set_width), nn.Tanh(),
                                 nn.Linear(config.set_width, config.set_width), nn.Tanh())
        self.head_x = nn.Linear(config.ego_width, config.head_width, bias=False)
        self.head_h = nn.Linear(config.set_width, config.head_width)
        self.head = nn.Sequential(nn.Tanh(), nn.Linear(config.head_width, config.head_width),
                                  nn.Tanh(), nn.Linear(config.head_width, 1))
        self.register_buffer("length_scale", torch.tensor(3.0))
        self.register_buffer("cutoff", torch.tensor(2.0 * trained_with.sensing_radius + 1.0))
        self.register_buffer("ego_mean", torch.zeros(ego_in))
        self.register_buffer("ego_std", torch.ones(ego_in))

    def encode_ego(self, x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        feats = torch.cat([relative_pose(x, ref), x[..., 3:]], dim=-1)
        return self.head_x(self.ego((feats - self.ego_mean) / self.ego_std))

    def encode_history(self, h: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """(P, head_hidden) for neighbour sets h (P, K, 4) in frame ref (P, 3)."""
        hr = history_in_frame(h, ref)
        real = (hr[..., :2] ** 2).sum(-1) <= self.cutoff ** 2  # (P, K)
        f = self.phi(torch.cat([hr[..., :2] / self.length_scale, hr[..., 2:]], dim=-1))
        f = torch.where(real[..., None], f, torch.full_like(f, -1e9)).max(dim=1).values
        f = torch.where(real.any(dim=1, keepdim=True), f, torch.zeros_like(f))
        return self.head_h(f)

    def head_from(self, ego_code: torch.Tensor, hist_code: torch.Tensor) -> torch.Tensor:
        return self.head(ego_code + hist_code).squeeze(-1)

    def forward(self, x: torch.Tensor, h: torch.Tensor, ref: torch.Tensor | None = None) -> torch.Tensor:
        ref = x[..., :3] if ref is None else ref
        return self.head_from(self.encode_ego(x, ref), self.encode_history(h, ref))

    def set_ego_normalisation(self, x: torch.Tensor) -> None:
        feats = torch.cat([relative_pose(x, x[..., :3]), x[..., 3:]], dim=-1)
        self.ego_mean.copy_(feats.mean(0))
        self.ego_mean[:4] = 0.0
        self.ego_std.copy_(feats.std(0).clamp_min(1e-3))
        self.ego_std[:4] = 1.0

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())
