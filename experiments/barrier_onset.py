"""Where a car barrier turns positive: the distance ahead of the car at which B > 0 for a
pedestrian walking head-on, per car speed.

    python -m experiments.barrier_onset --barriers paper=checkpoints/sncbf_car_p2_paper.pt,...

The car stands at the origin heading +x at each of --speeds [m/s] (the other state
components 0); one pedestrian on its axis walks toward it at --pedestrian-speed [m/s],
its k-period history a straight line at the control period. Each barrier (one member,
B(x, h) in the frame of x) is scored with the pedestrian's centre at each of --distances
[m] ahead of the car's root. The onset is the smallest grid distance from which B > 0 at
it and at every larger one ("-" when B is not positive at the largest). The computation
has no randomness, so the command takes no seed. Writes results/barrier_onset/
(summary.json with each barrier's values and onsets, table.md) in one piece.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_json_atomic
from sncbf_mj.common.paths import RESULTS_DIR
from sncbf_mj.common.provenance import provenance
from sncbf_mj.common.validation import check_real
from sncbf_mj.models.barrier_checkpoint import load_sncbf
from sncbf_mj.scenarios.navigation import NavConfig


@dataclass(frozen=True)
class Args:
    barriers: str = ("paper=checkpoints/sncbf_car_p2_paper.pt,"
                     "lead0=checkpoints/sncbf_car_p2_lead0.pt,"
                     "defaults=checkpoints/sncbf_car_p2.pt")
    """Comma-separated NAME=PATH car barrier checkpoints, one table column each."""
    labels: str = "`--paper`,defaults with `--ego-lead 0`,defaults"
    """Comma-separated column headings, one per barrier ("": the names)."""
    speeds: tuple[float, ...] = (0.0, 1.0, 2.0)
    """[m/s] the car's forward speeds, one table row each."""
    distances: tuple[float, ...] = (0.6, 0.8, 1.0, 1.3, 1.6, 2.0, 2.5)
    """[m] the pedestrian's centre ahead of the car's root, increasing."""
    pedestrian_speed: float = 1.0
    """[m/s] the pedestrian's walking speed toward the car."""
    out: str = ""
    """Run folder; default results/barrier_onset."""

    def __post_init__(self):
        if list(self.distances) != sorted(set(self.distances)) or not self.distances:
            raise ValueError(f"--distances {self.distances}: give distinct distances in "
                             f"increasing order")
        for i, d in enumerate(self.distances):
            check_real(f"--distances[{i}]", d, low=0.0, low_open=True)
        for i, v in enumerate(self.speeds):
            check_real(f"--speeds[{i}]", v)
        check_real("--pedestrian-speed", self.pedestrian_speed, low=0.0)
        named, labels = self.named_barriers(), self.labels.split(",")
        if self.labels and len(labels) != len(named):
            raise ValueError(f"--labels names {len(labels)} columns for {len(named)} barriers; "
                             f"give one per barrier or none")

    def named_barriers(self) -> list[tuple[str, str]]:
        pairs = [item.split("=", 1) for item in self.barriers.split(",") if item]
        if not pairs or any(len(p) != 2 or not p[0] or not p[1] for p in pairs):
            raise ValueError(f"--barriers {self.barriers!r}: give NAME=PATH[,NAME=PATH...]")
        return [(name, path) for name, path in pairs]

    def column_labels(self) -> list[str]:
        """One heading per barrier: --labels, or the barriers' names."""
        return self.labels.split(",") if self.labels else [n for n, _ in self.named_barriers()]


def head_on_pairs(speed: float, distances: np.ndarray, pedestrian_speed: float,
                  history_len: int, dt: float) -> tuple[torch.Tensor, torch.Tensor]:
    """(D, 7) car states at the origin heading +x at `speed`, (D, k, 4) world-frame histories
    (oldest first) of a pedestrian reaching distances[j] ahead while walking toward -x."""
    x = torch.zeros(len(distances), 7)
    x[:, 3] = speed
    ago = dt * np.arange(history_len - 1, -1, -1)  # seconds before now, oldest first
    h = np.zeros((len(distances), history_len, 4))
    h[..., 0] = distances[:, None] + pedestrian_speed * ago[None]
    h[..., 2] = -pedestrian_speed
    return x, torch.as_tensor(h, dtype=torch.float32)


def onset(values: np.ndarray, distances: np.ndarray) -> float | None:
    """The smallest distance from which every value (ordered like distances) is > 0."""
    positive = values > 0
    if not positive[-1]:
        return None
    first = len(values) - int(np.argmin(positive[::-1])) if not positive.all() else 0
    return float(distances[first])


@torch.no_grad()
def barrier_values(path: str, a: Args) -> dict:
    """{speed: {"values": [B at each distance], "onset": m or None}} of one checkpoint."""
    model, _ = load_sncbf(path, robot="car")
    model.eval()
    distances = np.asarray(a.distances, dtype=float)
    out = {}
    for speed in a.speeds:
        x, h = head_on_pairs(speed, distances, a.pedestrian_speed, model.history_len,
                             NavConfig.control_dt)
        values = model(x, h).numpy().astype(float)
        out[f"{speed:g}"] = {"values": [round(v, 4) for v in values],
                             "onset": onset(values, distances)}
    return out


def onset_table(result: dict, labels: list[str], speeds) -> str:
    """Markdown: one row per car speed, one onset column per barrier."""
    names = list(result)
    lines = ["| car speed | " + " | ".join(labels) + " |", "|---" * (len(names) + 1) + "|"]
    for speed in speeds:
        cells = [result[n][f"{speed:g}"]["onset"] for n in names]
        lines.append(f"| {speed:g} m/s | "
                     + " | ".join("-" if c is None else f"{c:.1f}" for c in cells) + " |")
    return "\n".join(lines)


def main(a: Args) -> dict:
    run = Path(a.out) if a.out else RESULTS_DIR / "barrier_onset"
    named, labels = a.named_barriers(), a.column_labels()
    result = {name: barrier_values(path, a) for name, path in named}
    with StagedRun(run, "--out") as stage:
        summary = {"experiment": "barrier_onset", "barriers": dict(named), "onsets": result,
                   "args": dataclasses.asdict(a), "git": git_hash()}
        summary["provenance"] = provenance("experiments.barrier_onset", a, summary)
        write_json_atomic(stage.dir / "summary.json", summary)
        write_atomic(stage.dir / "table.md", (onset_table(result, labels, a.speeds) + "\n").encode())
    print(onset_table(result, labels, a.speeds))
    print(f"wrote {run}/")
    return result


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())
