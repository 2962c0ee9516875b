"""The SN-CBF training objective (paper Eq. 2), term by term.

    phi_gamma(z) = max(gamma + z, 0)
    L_safe   = mean over D_s of phi_gamma(-B(x, h))      B >= gamma on safe pairs
    L_unsafe = mean over D_u of phi_gamma(B(x, h))       B <= -gamma on unsafe pairs
    L_cbf    = mean over D   of phi_gamma(-Bdot - kappa * B(x, h)),
               Bdot = (B(x', h') - B(x, h)) / dt         (finite difference)

and, optionally (decrease_weight > 0; not in the paper), the decrease condition of the neural
CBF literature for the best of sampled actions through the learned dynamics:

    L_dec    = mean over safe D of phi_gamma(-(B* - B(x, h)) / dt - kappa * B(x, h)),
               B* = max_u B(f(x, u), h')                 f: the learned dynamics

which asks that from every safe state some action keeps the barrier from falling faster
than kappa allows (the set's forward invariance), and so pushes B down at states from
which every action leads out of the set. With the gradient through B*, the term can
also be met by raising B at the successors, widening the set ahead. The backup form
(decrease_backup) scores B* without gradient and asks, only at pairs inside the set,

    L_dec    = mean over safe D of max((B(x, h) - B*) / dt - kappa * B(x, h), 0) [B(x, h) > 0]

a safety Bellman backup in hinge form: it lowers B at states whose best successor is low
and stops at the boundary. (With the margin gamma and no mask, a detached term is
violated wherever B < gamma / kappa, even by a flat barrier, and drives B down without
end.) B = 0 meets it wherever the best successor is at 0, so it can leave a plateau at
B ~ 0 where the sign of B is noise. Its discounted form (decrease_discount lambda > 0; the
discounted safety Bellman equation of Fisac et al. 2019) anchors the target to the safe
margin,

    L_dec    = mean over safe D of max((B(x, h) - T) / dt, 0),
               T = (1 - lambda) gamma + lambda min(gamma, B*)

whose fixed point is gamma where the best actions keep B* at gamma and falls toward
-gamma along chains of successors that reach D_u: a plateau at 0 rises, a doomed state
sinks.

Optionally (grade_weight > 0; not in the paper), graded safe margins: each safe pair has
a grade g in (0, 1] (1: far from the doomed set; training.viability.escape_fractions),
its safe hinge asks B >= gamma * g, and pairs with g < 1 also get the upper hinge

    L_grade  = mean over safe D with g < 1 of max(B(x, h) - gamma * g, 0)

so that B rises with the distance from the states without escape instead of sitting at
gamma on the whole safe set, and a margin tier on the aggregate means something.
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
    decrease_weight: float = 0.0
    """Weight of the decrease term L_dec (0: off, the paper's three terms)."""
    decrease_backup: bool = False
    """The decrease term's backup form: B* without gradient, no margin, only at pairs with
    B > 0 (False: the CBF hinge on the best action, gradient through both ends)."""
    decrease_discount: float = 0.0
    """lambda in [0, 1) of the backup form's discounted target T (module docstring; needs
    decrease_backup). 0: the plain backup form."""
    grade_weight: float = 0.0
    """Weight of the graded-margin term L_grade (0: off; the safe hinge then asks
    B >= gamma everywhere, the paper's)."""

    def __post_init__(self):
        check_real("LossConfig.gamma", self.gamma, low=0.0, low_open=True)
        check_real("LossConfig.kappa", self.kappa, low=0.0)
        for i, w in enumerate(self.weights):
            check_real(f"LossConfig.weights[{i}]", w, low=0.0)
        check_real("LossConfig.decrease_weight", self.decrease_weight, low=0.0)
        check_real("LossConfig.grade_weight", self.grade_weight, low=0.0)
        check_real("LossConfig.decrease_discount", self.decrease_discount, low=0.0, high=1.0,
                   high_open=True)
        if self.decrease_discount and not self.decrease_backup:
            raise ValueError(f"LossConfig.decrease_discount={self.decrease_discount} is the "
                             "backup form's target: set --decrease-backup, or "
                             "--decrease-discount 0")

def phi(z: torch.Tensor, gamma: float) -> torch.Tensor:
    return torch.relu(gamma + z)


def _mean(t: torch.Tensor) -> torch.Tensor:
    return t.mean() if t.numel() else t.new_zeros(())


def safe_loss(b_safe: torch.Tensor, gamma: float | torch.Tensor) -> torch.Tensor:
    """gamma: the margin, or (B,) margins per pair (graded)."""
    return _mean(phi(-b_safe, gamma))


def grade_loss(b_safe: torch.Tensor, grade: torch.Tensor, gamma: float) -> torch.Tensor:
    """b_safe (B,), grade (B,) in (0, 1]: the upper hinge max(B - gamma * g, 0) on the
    pairs with g < 1."""
    graded = grade < 1.0
    return _mean(torch.relu(b_safe[graded] - gamma * grade[graded]))


def unsafe_loss(b_unsafe: torch.Tensor, gamma: float) -> torch.Tensor:
    return _mean(phi(b_unsafe, gamma))


def cbf_loss(b: torch.Tensor, b_next: torch.Tensor, cfg: LossConfig, dt: float) -> torch.Tensor:
    """dt [s]: time between x and x' (the scenario's control period)."""
    b_dot = (b_next - b) / dt
    return _mean(phi(-b_dot - cfg.kappa * b, cfg.gamma))


def decrease_loss(b: torch.Tensor, b_best: torch.Tensor, cfg: LossConfig, dt: float) -> torch.Tensor:
    """b (B,) at safe pairs, b_best (B,) the largest B over their sampled actions' predicted
    next states: the CBF hinge on the best action (0 when some action satisfies it), or
    its backup form (cfg.decrease_backup; b_best then carries no gradient), plain or
    discounted (cfg.decrease_discount)."""
    if not cfg.decrease_backup:
        return cbf_loss(b, b_best, cfg, dt)
    if cfg.decrease_discount:
        lam, g = cfg.decrease_discount, cfg.gamma
        target = (1 - lam) * g + lam * torch.clamp(b_best, max=g)
        return _mean(torch.relu((b - target) / dt))
    violation = torch.relu((b - b_best) / dt - cfg.kappa * b)
    return _mean(violation * (b > 0))


def total_loss(b: torch.Tensor, unsafe: torch.Tensor, b_next: torch.Tensor,
               has_next: torch.Tensor, cfg: LossConfig, dt: float,
               b_best: torch.Tensor | None = None,
               best_rows: torch.Tensor | None = None,
               grade: torch.Tensor | None = None,
               b_decrease: torch.Tensor | None = None) -> tuple[torch.Tensor, dict[str, float]]:
    """b (B,), unsafe (B,) bool, b_next (B,), has_next (B,) bool, dt [s] -> (loss, terms).
    With the decrease term on: b_best (R,) the best sampled action's B at rows
    best_rows (R,) of the batch, and b_decrease (R,) the B it is compared with there
    (default b[best_rows]; the trainer's "aggregate" target passes the scene's minimum).
    With the graded margins on: grade (B,) in (0, 1]."""
    if cfg.grade_weight and grade is None:
        raise ValueError("LossConfig.grade_weight > 0 but no grades were given (the "
                         "trainer's data need PairTensors.grade)")
    graded = bool(cfg.grade_weight)
    ls = safe_loss(b[~unsafe], cfg.gamma * grade[~unsafe] if graded else cfg.gamma)
    lu = unsafe_loss(b[unsafe], cfg.gamma)
    lc = cbf_loss(b[has_next], b_next[has_next], cfg, dt)
    ws, wu, wc = cfg.weights
    loss = ws * ls + wu * lu + wc * lc
    terms = {"safe": ls.item(), "unsafe": lu.item(), "cbf": lc.item()}
    if cfg.decrease_weight:
        if b_best is None:
            raise ValueError("LossConfig.decrease_weight > 0 but no sampled next states were "
                             "given (the trainer needs the learned dynamics: dynamics=)")
        ld = decrease_loss(b[best_rows] if b_decrease is None else b_decrease, b_best, cfg, dt)
        loss = loss + cfg.decrease_weight * ld
        terms["decrease"] = ld.item()
    if graded:
        lg = grade_loss(b[~unsafe], grade[~unsafe], cfg.gamma)
        loss = loss + cfg.grade_weight * lg
        terms["grade"] = lg.item()
    terms["total"] = loss.item()
    return loss, terms
