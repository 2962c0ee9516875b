"""Checks for config and command-line values where they enter, with messages that name
the setting, its bounds and the fix. Nothing is clipped: a bad value is an error."""
from __future__ import annotations

import math
import numbers


def check_int(name: str, value, low: int | None = None, high: int | None = None,
              fix: str = "") -> int:
    """`value` as an int in [low, high], or TypeError/ValueError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be a whole number, got {value!r} ({type(value).__name__})"
                        + (f"; {fix}" if fix else ""))
    _check_bounds(name, value, low, high, False, False, fix)
    return int(value)


def check_real(name: str, value, low: float | None = None, high: float | None = None,
               low_open: bool = False, high_open: bool = False, fix: str = "") -> float:
    """`value` as a finite float within the bounds (open ends exclude the bound)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})"
                        + (f"; {fix}" if fix else ""))
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value}" + (f"; {fix}" if fix else ""))
    _check_bounds(name, value, low, high, low_open, high_open, fix)
    return float(value)


def _check_bounds(name, value, low, high, low_open, high_open, fix) -> None:
    bad_low = low is not None and (value <= low if low_open else value < low)
    bad_high = high is not None and (value >= high if high_open else value > high)
    if bad_low or bad_high:
        lo = "" if low is None else f"{'>' if low_open else '>='} {low}"
        hi = "" if high is None else f"{'<' if high_open else '<='} {high}"
        bounds = " and ".join(b for b in (lo, hi) if b)
        raise ValueError(f"{name} must be {bounds}, got {value}" + (f"; {fix}" if fix else ""))
