"""An ensemble of SN-CBFs: B(x, h) = mean_k B_k(x, h) (rule "mean", the navigation
controllers') or min_k B_k(x, h) (rule "min", the highway's: safe only where every
member says so), with the SNCBF interface.

The controller and the level-set renderer call encode_ego, encode_history and
head_from (see model.py); here each code is the members' codes side by side on the last
dimension, (..., sum_k H_k), so the controller's broadcasting and its once-per-action /
once-per-pedestrian caching work unchanged. Members are independent trainings (e.g.
`experiments.train_sncbf --seed 0/1/2 --out ...`); averaging them smooths the errors of
each one's zero level set, which the nearest-goal rule otherwise rides (README).
Cost: K times one barrier's.
"""
from __future__ import annotations

from pathlib import Path

import torch
from torch import nn

from sncbf_mj.common.checkpoints import CheckpointError
from sncbf_mj.models.barrier_checkpoint import load_sncbf
from sncbf_mj.models.barrier import SNCBF


RULES = ("mean", "min")


class SNCBFEnsemble(nn.Module):
    def __init__(self, members: list[SNCBF], rule: str = "mean"):
        super().__init__()
        if not members:
            raise ValueError("an SN-CBF ensemble needs at least one member")
        if rule not in RULES:
            raise ValueError(f"ensemble rule {rule!r}: choose one of {RULES}")
        self.rule = rule
        dims = {(m.state_dim, m.history_len, m.trained_with) for m in members}
        if len(dims) > 1:
            raise ValueError("ensemble members disagree on (state_dim, history_len, "
                             f"training γ and sensing radius): {dims}")
        self.members = nn.ModuleList(members)
        self.state_dim, self.history_len = members[0].state_dim, members[0].history_len
        self.trained_with = members[0].trained_with
        self._widths = [m.head_x.out_features for m in members]

    def encode_ego(self, x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """(B, sum_k H_k) members' ego codes side by side."""
        return torch.cat([m.encode_ego(x, ref) for m in self.members], dim=-1)

    def encode_history(self, h: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """(P, sum_k H_k) members' history codes side by side."""
        return torch.cat([m.encode_history(h, ref) for m in self.members], dim=-1)

    def head_from(self, ego_code: torch.Tensor, hist_code: torch.Tensor) -> torch.Tensor:
        """The members' B combined by the rule; broadcasting as in SNCBF.head_from."""
        egos = torch.split(ego_code, self._widths, dim=-1)
        hists = torch.split(hist_code, self._widths, dim=-1)
        b = torch.stack([m.head_from(e, c) for m, e, c in zip(self.members, egos, hists)])
        return b.mean(0) if self.rule == "mean" else b.min(0).values

    def forward(self, x: torch.Tensor, h: torch.Tensor, ref: torch.Tensor | None = None) -> torch.Tensor:
        ref = x[..., :3] if ref is None else ref
        return self.head_from(self.encode_ego(x, ref), self.encode_history(h, ref))


def load_barrier(paths: str | Path, robot: str | None = None,
                 history_len: int | None = None, rule: str = "mean") -> SNCBF | SNCBFEnsemble:
    """One checkpoint, or comma-separated checkpoints as an SNCBFEnsemble (`rule`)."""
    parts = [p.strip() for p in str(paths).split(",")]
    if any(not p for p in parts):
        raise CheckpointError(f"empty checkpoint path in {str(paths)!r}: give PATH or PATH,PATH,...")
    models = [load_sncbf(p, robot=robot, history_len=history_len)[0] for p in parts]
    return models[0] if len(models) == 1 else SNCBFEnsemble(models, rule)
