"""Next-state predictors for a crowd (paper Sec. IV, Fig. 3): CoSM, CSM, ICSM and
constant velocity.

Every predictor maps the crowd's histories to each pedestrian's next velocity:

    histories  (N, k, 4) or (B, N, k, 4)  world frame, oldest first: (px, py, vx, vy) [m, m/s]
    ->         (N, 2)     next velocity [m/s]; the next position is p + v' * dt, as ORCA
                          moves its agents.

All inputs are made translation-invariant: a pedestrian's own history is taken
relative to its current position, and others' states relative to it as well.

- CSM (collective -> sequential): one shared LSTM on a single pedestrian's own history.
- ICSM: the CSM LSTM, plus the current relative states of the pedestrians within
  `radius` of it, each through a small MLP and max-pooled (order-free; no neighbours:
  zeros), joined in the head.
- CoSM: a deep-sets encoder over every pedestrian's full history (relative to the
  target), mean-pooled over the whole crowd and joined with the target's own encoding:
  permutation-invariant and defined at any N, but the pooled feature's distribution
  moves with the density.
- ConstantVelocity: v' = v (the floor reference).
"""
from __future__ import annotations

import abc
from dataclasses import dataclass

import torch
from torch import nn

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.models.pooling import masked_max

PREDICTORS = ("cosm", "csm", "icsm", "constant_velocity")


@dataclass(frozen=True)
class PredictorConfig:
    history_len: int = 8
    hidden: int = 64
    """Width of the LSTMs, encoders and heads."""
    radius: float = 3.0
    """[m] ICSM's neighbourhood."""
    max_neighbors: int = 16
    """ICSM keeps this many nearest neighbours within `radius` (ORCA's own limit is 10)."""

    def __post_init__(self):
        check_int("PredictorConfig.history_len", self.history_len, low=1)
        check_int("PredictorConfig.hidden", self.hidden, low=1)
        check_int("PredictorConfig.max_neighbors", self.max_neighbors, low=1)
        check_real("PredictorConfig.radius", self.radius, low=0.0, low_open=True)


def own_relative(h: torch.Tensor) -> torch.Tensor:
    """(..., k, 4): each history's positions relative to its own current position."""
    return torch.cat([h[..., :2] - h[..., -1:, :2], h[..., 2:]], dim=-1)


def _mlp(i: int, w: int, o: int, zero_last: bool = False) -> nn.Sequential:
    net = nn.Sequential(nn.Linear(i, w), nn.Tanh(), nn.Linear(w, w), nn.Tanh(), nn.Linear(w, o))
    if zero_last:  # a residual head starts as constant velocity
        nn.init.zeros_(net[-1].weight)
        nn.init.zeros_(net[-1].bias)
    return net


class CrowdPredictor(nn.Module, abc.ABC):
    """Base: forward takes one crowd (N, k, 4) or a batch of equal-size crowds
    (B, N, k, 4) and returns (N, 2) or (B, N, 2) next velocities [m/s]."""

    def __init__(self, cfg: PredictorConfig):
        super().__init__()
        self.cfg = cfg

    def forward(self, h: torch.Tensor) -> torch.Tensor:
        if h.dim() == 3:
            return self.predict(h[None])[0]
        return self.predict(h)

    @abc.abstractmethod
    def predict(self, h: torch.Tensor) -> torch.Tensor:
        """(B, N, k, 4) histories -> (B, N, 2) next velocities [m/s]."""


class ConstantVelocity(CrowdPredictor):
    def __init__(self, cfg: PredictorConfig = PredictorConfig()):
        super().__init__(cfg)

    def predict(self, h: torch.Tensor) -> torch.Tensor:
        return h[..., -1, 2:]


class CSM(CrowdPredictor):
    def __init__(self, cfg: PredictorConfig = PredictorConfig()):
        super().__init__(cfg)
        self.lstm = nn.LSTM(4, cfg.hidden, batch_first=True)
        self.head = _mlp(cfg.hidden, cfg.hidden, 2, zero_last=True)

    def encode(self, h: torch.Tensor) -> torch.Tensor:
        """(B, N, hidden): the LSTM's last output on each pedestrian's own history."""
        b, n, k, _ = h.shape
        return self.lstm(own_relative(h).reshape(b * n, k, 4))[0][:, -1].reshape(b, n, -1)

    def predict(self, h: torch.Tensor) -> torch.Tensor:
        return h[..., -1, 2:] + self.head(self.encode(h))


def nearest_neighbours(h: torch.Tensor, radius: float, m: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Current relative states (B, N, m, 4) of each pedestrian's m nearest others within
    `radius` (zeros for padding), and their mask (B, N, m), False for padding."""
    b, n = h.shape[:2]
    if n < 2:
        return torch.zeros((b, n, 1, 4)), torch.zeros((b, n, 1), dtype=torch.bool)
    now = h[:, :, -1]  # (B, N, 4)
    rel = now[:, None, :, :] - now[:, :, None, :]  # (B, N, N, 4): j relative to i
    d2 = (rel[..., :2] ** 2).sum(-1) + torch.diag(torch.full((n,), float("inf")))
    d2k, idx = torch.topk(d2, min(m, n - 1), dim=-1, largest=False)
    mask = d2k <= radius ** 2
    nb = torch.gather(rel, 2, idx[..., None].expand(-1, -1, -1, 4))
    return nb * mask[..., None], mask


class ICSM(CSM):
    def __init__(self, cfg: PredictorConfig = PredictorConfig()):
        super().__init__(cfg)
        w = cfg.hidden // 2
        self.neighbour = nn.Sequential(nn.Linear(4, w), nn.Tanh(), nn.Linear(w, w))
        self.head = _mlp(cfg.hidden + w, cfg.hidden, 2, zero_last=True)

    def predict(self, h: torch.Tensor) -> torch.Tensor:
        nb, mask = nearest_neighbours(h, self.cfg.radius, self.cfg.max_neighbors)
        f = masked_max(self.neighbour(nb), mask)  # (B, N, w)
        return h[..., -1, 2:] + self.head(torch.cat([self.encode(h), f], dim=-1))


class CoSM(CrowdPredictor):
    def __init__(self, cfg: PredictorConfig = PredictorConfig()):
        super().__init__(cfg)
        k, w = cfg.history_len, cfg.hidden
        self.own = _mlp(4 * k, w, w)
        self.other = _mlp(4 * k, w, w)
        self.head = _mlp(2 * w, w, 2, zero_last=True)

    def predict(self, h: torch.Tensor, chunk: int = 64) -> torch.Tensor:
        b, n, k, _ = h.shape
        own = self.own(own_relative(h).reshape(b, n, 4 * k))
        pooled = []
        for s in range(0, n, chunk):  # (B, c, N, k, 4): every history relative to target i
            ref = h[:, s:s + chunk, -1, :2]
            rel = torch.cat([h[:, None, :, :, :2] - ref[:, :, None, None, :],
                             h[:, None, :, :, 2:].expand(-1, ref.shape[1], -1, -1, -1)], dim=-1)
            pooled.append(self.other(rel.reshape(b, ref.shape[1], n, 4 * k)).mean(dim=2))
        return h[..., -1, 2:] + self.head(torch.cat([own, torch.cat(pooled, dim=1)], dim=-1))


def make_predictor(name: str, cfg: PredictorConfig = PredictorConfig()) -> CrowdPredictor:
    classes = {"cosm": CoSM, "csm": CSM, "icsm": ICSM, "constant_velocity": ConstantVelocity}
    if name not in classes:
        raise ValueError(f"unknown predictor {name!r}; choose one of {PREDICTORS}")
    return classes[name](cfg)


def parameter_count(model: nn.Module) -> int:
    return sum(p.numel() for p in model.parameters())
