"""The aggregated barrier on a grid of robot positions (paper Fig. 2c, the video's level sets)."""
from __future__ import annotations

import numpy as np
import torch

from sncbf_mj.models.aggregate import aggregate

TILE = 0.5
"""[m] grid points are scored in the frame of their tile's centre: within 0.35 m of the
point, inside the reference-frame jitter the barrier is trained with (0.3 m, 0.4 rad)."""


@torch.no_grad()
def landscape(model, x: np.ndarray, histories: np.ndarray, half: float = 3.0, n: int = 61,
              tile: float = TILE) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Aggregated barrier at robot positions around x (heading and velocity kept).

    model: an SNCBF or SNCBFEnsemble; its training γ is the clip b and obstacles
    farther than its training sensing radius from a grid point count as 1, as in the
    controller. histories (P, k, 4) world frame. Each grid state is scored in the frame
    of its `tile` x `tile` tile's centre (heading: x's), so each history is encoded once
    per tile rather than once per grid point; tile 0 scores every point in its own frame.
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
    if tile > 0:
        cell = np.floor((states[:, :2] - x[:2] + half) / tile).astype(np.int64)
        keys, tile_of = np.unique(cell, axis=0, return_inverse=True)
        centres = x[:2] - half + (keys + 0.5) * tile
        refs = torch.as_tensor(np.column_stack([centres, np.full(len(keys), x[2])]), dtype=torch.float32)
        tile_of = torch.as_tensor(tile_of.reshape(-1))
    else:
        refs, tile_of = s[:, :3], torch.arange(len(s))
    ego = model.encode_ego(s, refs[tile_of])  # (G, H)
    t = model.trained_with
    near = torch.cdist(s[:, :2], h[:, -1, :2]) <= t.sensing_radius  # (G, P)
    g, p = torch.nonzero(near, as_tuple=True)  # only pairs within the radius are scored
    b = torch.full(near.shape, float("inf"))
    if len(g):
        # encode each (tile, pedestrian) history once, only for pairs that are needed
        tp = tile_of[g] * len(h) + p
        needed, slot = torch.unique(tp, return_inverse=True)
        hist = model.encode_history(h[needed % len(h)], refs[needed // len(h)])
        b[g, p] = model.head_from(ego[g], hist[slot])
    return xs, ys, aggregate(b, t.gamma, mask=near).reshape(n, n).numpy()
