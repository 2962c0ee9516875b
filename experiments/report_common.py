"""What every derived table reads: committed run folders (docs/runs/<run>/) and the counts
of discordant pairs that the exact McNemar test takes."""
from __future__ import annotations

import csv
import json
from pathlib import Path

from sncbf_mj.common.paths import REPO_DIR

RUNS = REPO_DIR / "docs" / "runs"
ROBOT_NAMES = {"single_integrator": "single integrator", "double_integrator": "double integrator",
               "dubins": "Dubins", "car": "car", "holonomic": "holonomic"}


def run_episodes(run: str) -> list[dict]:
    path = RUNS / run / "episodes.csv"
    if not path.is_file():
        raise ValueError(f"no committed docs/runs/{run}/episodes.csv")
    with path.open() as f:
        return list(csv.DictReader(f))


def load_json(path: Path) -> dict:
    if not path.is_file():
        raise ValueError(f"no committed {path.relative_to(REPO_DIR)}")
    return json.loads(path.read_text())


def fmt_p(p: float) -> str:
    return f"{p:.2g}" if p >= 1e-3 else f"{p:.1e}"


def discordant(first: dict, second: dict) -> tuple[int, int]:
    """(only first fails, only second fails) over the keys both have; values: failed."""
    shared = [k for k in first if k in second]
    return (sum(first[k] and not second[k] for k in shared),
            sum(second[k] and not first[k] for k in shared))
