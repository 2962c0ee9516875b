"""Order-free pooling over a padded set."""
from __future__ import annotations

import torch


def masked_max(f: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Elementwise max of features f (..., m, w) over the m members where mask (..., m)
    is True; zeros where no member is. Padding never reaches the result."""
    pooled = torch.where(mask[..., None], f, torch.full_like(f, -torch.inf)).max(dim=-2).values
    return torch.where(mask.any(dim=-1, keepdim=True), pooled, torch.zeros_like(pooled))
