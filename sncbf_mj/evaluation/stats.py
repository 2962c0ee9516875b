"""Paired comparisons of two controllers on the same episodes."""
from __future__ import annotations

import math


def exact_mcnemar(b: int, c: int) -> float:
    """Two-sided exact McNemar p-value from the discordant counts: b episodes that only
    the first controller fails, c that only the second fails (binomial, p = 1/2)."""
    n = b + c
    if n == 0:
        return 1.0
    tail = sum(math.comb(n, k) for k in range(min(b, c) + 1)) / 2 ** n
    return min(1.0, 2.0 * tail)


def paired_failures(rows: list[dict], first: str, second: str) -> dict:
    """Discordant failure counts and the exact McNemar p of two controllers' rows,
    paired by (seed, episode)."""
    fail = {}
    for r in rows:
        if r["controller"] in (first, second):
            fail.setdefault((r["seed"], r["episode"]), {})[r["controller"]] = not r["success"]
    pairs = [v for v in fail.values() if len(v) == 2]
    if not pairs:
        raise ValueError(f"no episodes shared by {first!r} and {second!r}")
    only_first = sum(v[first] and not v[second] for v in pairs)
    only_second = sum(v[second] and not v[first] for v in pairs)
    return {"first": first, "second": second, "episodes": len(pairs),
            "failures": (sum(v[first] for v in pairs), sum(v[second] for v in pairs)),
            "only_first_fails": only_first, "only_second_fails": only_second,
            "exact_mcnemar_p": exact_mcnemar(only_first, only_second)}


def binomial_interval(k: int, n: int, z: float = 1.96) -> tuple[float, float]:
    """Wilson score interval (95% by default) of a rate of k events in n trials."""
    if n <= 0:
        raise ValueError("binomial_interval needs n >= 1 trials")
    p = k / n
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * ((p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5) / (1 + z * z / n)
    return (max(0.0, centre - half), min(1.0, centre + half))
