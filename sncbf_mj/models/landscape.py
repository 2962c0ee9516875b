"""The aggregated barrier on a grid of robot positions (paper Fig. 2c, the video's level sets)."""
from __future__ import annotations

import numpy as np
import torch

from sncbf_mj.models.aggregate import aggregate


@torch.no_grad()
def landscape(model, x: np.ndarray, histories: np.ndarray, half: float = 3.0, n: int = 61
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Aggregated barrier at robot positions around x (heading and velocity kept).

    model: an SNCBF or SNCBFEnsemble; its training γ is the clip b and obstacles
    farther than its training sensing radius from a grid point count as 1, as in the
    controller. histories (P, k, 4) world frame. Every grid state is scored in its own
    frame (the model is trained for references within about one control step of x).
    Returns grid xs (n,), ys (n,), values (n, n) with rows along y."""
    xs = x[0] + np.linspace(-half, half, n)
    ys = x[1] + np.linspace(-half, half, n)
    gx, gy = np.meshgrid(xs, ys)
    states = np.repeat(x[None], n * n, 0)
    states[:, 0], states[:, 1] = gx.ravel(), gy.ravel()
    s = torch.as_tensor(states, dtype=torch.float32)
    h = torch.as_tensor(histories, dtype=torch.float32)
    if len(h) == 0:
        return xs, ys, np.ones((n, n))
    ego = model.encode_ego(s, s[:, :3])  # (G, H)
    vals = []
    for j in range(len(h)):
        hist = model.encode_history(h[j:j + 1].expand(len(s), -1, -1), s[:, :3])
        vals.append(model.head_from(ego, hist))
    b = torch.stack(vals, -1)  # (G, P)
    dist = torch.cdist(s[:, :2], h[:, -1, :2])
    t = model.trained_with
    return xs, ys, aggregate(b, t.gamma, mask=dist <= t.sensing_radius).reshape(n, n).numpy()
