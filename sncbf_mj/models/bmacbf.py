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
from sncbf_mj.models.barrier import BarrierTraining, FactoredBarrier, history_in_frame
from sncbf_mj.models.pooling import masked_max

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


class BMACBF(FactoredBarrier):
    """B(x, N) for one robot type; see the module docstring for shapes."""

    pooled = True
    """One value per robot state and neighbour set (not one per obstacle)."""

    def __init__(self, state_dim: int, trained_with: BarrierTraining,
                 config: BMACBFConfig = BMACBFConfig()):
        super().__init__(state_dim, trained_with, config.ego_width, config.head_width)
        self.config = config
        self.history_len = 1  # current states only
        self.phi = nn.Sequential(nn.Linear(4, config.set_width), nn.Tanh(),
                                 nn.Linear(config.set_width, config.set_width), nn.Tanh())
        self.head_h = nn.Linear(config.set_width, config.head_width)
        self.register_buffer("cutoff", torch.tensor(2.0 * trained_with.sensing_radius + 1.0))

    def encode_history(self, h: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """(P, head_width) for neighbour sets h (P, K, 4) in frame ref (P, 3)."""
        real = (history_in_frame(h, ref)[..., :2] ** 2).sum(-1) <= self.cutoff ** 2  # (P, K)
        return self.head_h(masked_max(self.phi(self.scaled_in_frame(h, ref)), real))
