"""The SN-CBF training objective (paper Eq. 2), term by term.

    phi_gamma(z) = max(gamma + z, 0)
    L_safe   = mean over D_s of phi_gamma(-B(x, h))      B >= gamma on safe pairs
    L_unsafe = mean over D_u of phi_gamma(B(x, h))       B <= -gamma on unsafe pairs
    L_cbf    = mean over D   of phi_gamma(-Bdot - kappa * B(x, h)),
               Bdot = (B(x', h') - B(x, h)) / dt         (finite difference)
"""
from __future__ import annotations

from dataclasses import dataclass

import torch

from sncbf_mj.common.validation import check_real


@dataclass(frozen=True)
class LossConfig:
    gamma: float = 0.1
    """Margin of every hinge."""
    kappa: float = 1.0
    """[1/s] alpha(B) = kappa * B, the class-K function of the CBF condition."""
    weights: tuple[float, float, float] = (1.0, 1.0, 1.0)
    """Weights of (safe, unsafe, cbf)."""

    def __post_init__(self):
        check_real("LossConfig.gamma", self.gamma, low=0.0, low_open=True)
        check_real("LossConfig.kappa", self.kappa, low=0.0)
        for i, w in enumerate(self.weights):
            check_real(f"LossConfig.weights[{i}]", w, low=0.0)

def phi(z: torch.Tensor, gamma: float) -> torch.Tensor:
    return torch.relu(gamma + z)


def _mean(t: torch.Tensor) -> torch.Tensor:
    return t.mean() if t.numel() else t.new_zeros(())


def safe_loss(b_safe: torch.Tensor, gamma: float) -> torch.Tensor:
    return _mean(phi(-b_safe, gamma))


def unsafe_loss(b_unsafe: torch.Tensor, gamma: float) -> torch.Tensor:
    return _mean(phi(b_unsafe, gamma))


def cbf_loss(b: torch.Tensor, b_next: torch.Tensor, cfg: LossConfig, dt: float) -> torch.Tensor:
    """dt [s]: time between x and x' (the scenario's control period)."""
    b_dot = (b_next - b) / dt
    return _mean(phi(-b_dot - cfg.kappa * b, cfg.gamma))


def total_loss(b: torch.Tensor, unsafe: torch.Tensor, b_next: torch.Tensor,
               has_next: torch.Tensor, cfg: LossConfig, dt: float) -> tuple[torch.Tensor, dict[str, float]]:
    """b (B,), unsafe (B,) bool, b_next (B,), has_next (B,) bool, dt [s] -> (loss, terms)."""
    ls = safe_loss(b[~unsafe], cfg.gamma)
    lu = unsafe_loss(b[unsafe], cfg.gamma)
    lc = cbf_loss(b[has_next], b_next[has_next], cfg, dt)
    ws, wu, wc = cfg.weights
    loss = ws * ls + wu * lu + wc * lc
    return loss, {"safe": ls.item(), "unsafe": lu.item(), "cbf": lc.item(), "total": loss.item()}
