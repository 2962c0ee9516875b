"""The sequential neural barrier B(x, h) = MLP([MLP(x), LSTM(h)]) (paper Sec. V.A).

Inputs (batched over pairs):
    x    (B, n)     ego state in the world frame, (x, y, yaw, rest...)
    h    (B, k, 4)  one obstacle's last k states in the world frame, oldest first:
                    (px, py, vx, vy)
    ref  (B, 3)     the reference pose (x, y, yaw) that both are expressed in;
                    default: the pose held in x.
Inside the model both x and h are re-expressed relative to `ref`: the ego MLP sees
x's pose relative to ref (dx, dy, cos dyaw, sin dyaw) plus x's pose-free part, and the
LSTM sees h's positions relative to ref and its velocities rotated into ref. So B
depends only on relative geometry: translating or rotating the whole scene (x, h and
ref together) leaves it unchanged.

Why a separate ref: the online controller scores many candidate next states x' against
one history h. With ref = the robot's current pose, h's encoding is the same for every
candidate, so the LSTM runs once per obstacle and the head's first layer is factored,
    W [e_x; e_h] + c = (W_x e_x) + (W_h e_h + c),
once per action and once per obstacle, then broadcast. Training augments ref with
random offsets of the size of one control step (0.3 m, 0.4 rad), so B does not depend
on the choice of ref within that range; far outside it (ref metres away from x) B is
not trained and should not be used.
"""
from __future__ import annotations

import abc
from dataclasses import dataclass

import torch
from torch import nn

from sncbf_mj.common.validation import check_int


@dataclass(frozen=True)
class SNCBFConfig:
    ego_hidden: int = 64
    """Width of the ego MLP (2 layers)."""
    lstm_hidden: int = 64
    """LSTM hidden size (1 layer)."""
    head_hidden: int = 64
    """Width of the head MLP (2 hidden layers)."""

    def __post_init__(self):
        for name in ("ego_hidden", "lstm_hidden", "head_hidden"):
            check_int(f"SNCBFConfig.{name}", getattr(self, name), low=1)

@dataclass(frozen=True)
class BarrierTraining:
    """How a barrier was trained, as far as deploying it depends on it; saved with it."""

    gamma: float
    """The hinge margin: safe pairs were pushed to B >= gamma, so it is the deployed
    clip b of the aggregation (values at or above it count as fully safe)."""
    sensing_radius: float
    """[m] training pairs came from obstacles within this distance of the robot;
    controllers treat farther obstacles as factor 1."""


def relative_pose(x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """(..., 4) pose of x in the ref frame: dx, dy, cos dyaw, sin dyaw."""
    c, s = torch.cos(ref[..., 2]), torch.sin(ref[..., 2])
    d = x[..., :2] - ref[..., :2]
    dyaw = x[..., 2] - ref[..., 2]
    return torch.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1],
                        torch.cos(dyaw), torch.sin(dyaw)], dim=-1)


def history_in_frame(h: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    """(P, k, 4) world-frame history -> positions relative to ref, velocities rotated."""
    c = torch.cos(ref[:, 2])[:, None]
    s = torch.sin(ref[:, 2])[:, None]
    px, py = h[..., 0] - ref[:, None, 0], h[..., 1] - ref[:, None, 1]
    vx, vy = h[..., 2], h[..., 3]
    return torch.stack([c * px + s * py, -s * px + c * py, c * vx + s * vy, -s * vx + c * vy], -1)


class FactoredBarrier(nn.Module, abc.ABC):
    """What every barrier network here shares: the ego MLP on x's pose relative to ref
    (plus its pose-free part, normalised), and the factored head
    B = head(W_x e_x + (W_h e_h + c)). Subclasses give the obstacle encoder
    `encode_history` (its code through `head_h`)."""

    def __init__(self, state_dim: int, trained_with: BarrierTraining, ego_hidden: int,
                 head_hidden: int):
        super().__init__()
        self.state_dim, self.trained_with = state_dim, trained_with
        ego_in = 4 + state_dim - 3
        self.ego = nn.Sequential(nn.Linear(ego_in, ego_hidden), nn.Tanh(),
                                 nn.Linear(ego_hidden, ego_hidden), nn.Tanh())
        self.head_x = nn.Linear(ego_hidden, head_hidden, bias=False)
        self.head = nn.Sequential(nn.Tanh(), nn.Linear(head_hidden, head_hidden),
                                  nn.Tanh(), nn.Linear(head_hidden, 1))
        # input scales: positions [m] and velocities [m/s] are O(1); obstacle positions
        # reach the sensing radius, so they are divided by this length [m]
        self.register_buffer("length_scale", torch.tensor(3.0))
        # obstacle velocities [m/s] are divided by this speed (1 in the crowds; the
        # highway's traffic moves at 20-30 m/s)
        self.register_buffer("velocity_scale", torch.tensor(1.0))
        self.register_buffer("ego_mean", torch.zeros(ego_in))
        self.register_buffer("ego_std", torch.ones(ego_in))

    def encode_ego(self, x: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """(B, head_hidden): W_x e_x for states x (B, n) in frame ref (B, 3)."""
        feats = torch.cat([relative_pose(x, ref), x[..., 3:]], dim=-1)
        return self.head_x(self.ego((feats - self.ego_mean) / self.ego_std))

    @abc.abstractmethod
    def encode_history(self, h: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """(P, head_hidden): W_h e_h + c for obstacle inputs h (P, k, 4) in frame ref."""

    def scaled_in_frame(self, h: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """(P, k, 4) obstacle states in frame ref, positions divided by length_scale."""
        hr = history_in_frame(h, ref)
        return torch.cat([hr[..., :2] / self.length_scale, hr[..., 2:] / self.velocity_scale], dim=-1)

    def _load_from_state_dict(self, state_dict, prefix, *args, **kwargs):
        # checkpoints from before velocity_scale existed were trained with 1
        state_dict.setdefault(prefix + "velocity_scale", torch.tensor(1.0))
        super()._load_from_state_dict(state_dict, prefix, *args, **kwargs)

    def head_from(self, ego_code: torch.Tensor, hist_code: torch.Tensor) -> torch.Tensor:
        """B from summed first-layer codes; broadcasting (A, 1, H) + (1, P, H) -> (A, P)."""
        return self.head(ego_code + hist_code).squeeze(-1)

    def forward(self, x: torch.Tensor, h: torch.Tensor, ref: torch.Tensor | None = None) -> torch.Tensor:
        """(B,) barrier values for pairs (x_i, h_i); ref defaults to x's pose."""
        ref = x[..., :3] if ref is None else ref
        return self.head_from(self.encode_ego(x, ref), self.encode_history(h, ref))

    def set_ego_normalisation(self, x: torch.Tensor) -> None:
        feats = torch.cat([relative_pose(x, x[..., :3]), x[..., 3:]], dim=-1)
        self.ego_mean.copy_(feats.mean(0))
        self.ego_mean[:4] = 0.0  # keep the relative pose centred on the reference
        self.ego_std.copy_(feats.std(0).clamp_min(1e-3))
        self.ego_std[:4] = 1.0

    def n_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


class SNCBF(FactoredBarrier):
    """B(x, h) for one robot type; see the module docstring for shapes."""

    def __init__(self, state_dim: int, history_len: int, trained_with: BarrierTraining,
                 config: SNCBFConfig = SNCBFConfig()):
        super().__init__(state_dim, trained_with, config.ego_hidden, config.head_hidden)
        self.history_len, self.config = history_len, config
        self.lstm = nn.LSTM(4, config.lstm_hidden, batch_first=True)
        self.head_h = nn.Linear(config.lstm_hidden, config.head_hidden)

    def encode_history(self, h: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
        """(P, head_hidden): W_h e_h + c for histories h (P, k, 4) in frame ref (P, 3)."""
        _, (last, _) = self.lstm(self.scaled_in_frame(h, ref))
        return self.head_h(last[-1])
