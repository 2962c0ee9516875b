"""Non-overlapping placement of discs (pedestrians, robot start, goals)."""
from __future__ import annotations

import numpy as np

MAX_PACKING = 0.45
"""Largest fraction of the area that discs may cover; random sequential packing of
equal discs jams near 0.547, so beyond this dart throwing stalls."""


def sample_separated(rng: np.random.Generator, n: int, half_size: float, min_sep: float,
                     avoid: np.ndarray | None = None, avoid_sep: float = 0.0,
                     max_tries: int = 200) -> np.ndarray:
    """(n, 2) points in the square [-half_size, half_size]^2.

    Every two points are at least `min_sep` apart, and every point is at least
    `avoid_sep` from each row of `avoid` (m, 2). Raises ValueError naming the fix when
    the points cannot be placed.
    """
    if n == 0:
        return np.zeros((0, 2))
    side = 2.0 * half_size
    covered = n * np.pi * (0.5 * min_sep) ** 2
    if covered > MAX_PACKING * side * side:
        raise ValueError(
            f"cannot place {n} pedestrians {min_sep:.2f} m apart in a {side:.1f} m x "
            f"{side:.1f} m arena without overlap (they would cover "
            f"{covered / side**2:.0%} of it, limit {MAX_PACKING:.0%}); enlarge "
            "arena_half_size or use fewer pedestrians")
    avoid = np.zeros((0, 2)) if avoid is None else np.asarray(avoid, dtype=float).reshape(-1, 2)
    points = np.empty((n, 2))
    count = 0
    for _ in range(max_tries):
        need = n - count
        cand = rng.uniform(-half_size, half_size, size=(max(4 * need, 16), 2))
        if len(avoid):
            d = np.linalg.norm(cand[:, None] - avoid[None], axis=-1)
            cand = cand[np.all(d >= avoid_sep, axis=1)]
        for c in cand:  # sequential acceptance keeps the draw reproducible
            if count and np.min(np.sum((points[:count] - c) ** 2, axis=1)) < min_sep ** 2:
                continue
            points[count] = c
            count += 1
            if count == n:
                return points
    raise ValueError(
        f"placed only {count} of {n} pedestrians without overlap after {max_tries} rounds; "
        "enlarge arena_half_size or use fewer pedestrians")
