"""Aggregating per-obstacle barriers (paper Sec. VI).

    B_agg(x) = prod_i max(min(B(x, h_i), b) / b, 0)

Any B_i <= 0 makes the product 0 (unsafe); each factor is at most 1, so the result is
in [0, 1]; an obstacle with B_i >= b contributes exactly 1. Pedestrians outside the
sensing radius are given factor 1: a far obstacle's barrier is clipped at b anyway
(training pushes B >= gamma on safe pairs and the network saturates far away), so
skipping it agrees with the clip and saves its evaluation.
"""
from __future__ import annotations

import torch


def clipped_factor(b: torch.Tensor, b_clip: float) -> torch.Tensor:
    if b_clip <= 0:
        raise ValueError(f"the clip threshold b must be > 0, got {b_clip}")
    return torch.clamp(torch.clamp(b, max=b_clip) / b_clip, min=0.0)


def aggregate(b: torch.Tensor, b_clip: float, mask: torch.Tensor | None = None) -> torch.Tensor:
    """(..., P) barrier values -> (...,) aggregated value; `mask` False entries count as 1."""
    f = clipped_factor(b, b_clip)
    if mask is not None:
        f = torch.where(mask, f, torch.ones_like(f))
    return f.prod(dim=-1)
