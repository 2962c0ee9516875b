"""The highway's derived tables: the DQN runs' evaluation curves (from their committed
state) and the SN-CBF row of committed `experiments.highway` runs (docs/runs/<run>/), one
row per training variant, draw or ensemble."""
from __future__ import annotations

from typing import Callable

from experiments.report_common import RUNS, load_json
from sncbf_mj.common.paths import CHECKPOINTS


def dqn_curve(vehicles: int) -> str:
    """A DQN run's greedy evaluation curve (collision rate and mean return over its 20
    episodes) from its committed state (checkpoints/runs/v<N>_s0.state/progress.json),
    ten evaluations per row."""
    state = CHECKPOINTS / "runs" / f"v{vehicles}_s0.state" / "progress.json"
    evals = load_json(state)["progress"]["evaluations"]
    lines = []
    for start in range(0, len(evals), 10):
        part = evals[start:start + 10]
        head = " | ".join(f"{e['timesteps'] // 1000}k" for e in part)
        lines += [f"| decisions | {head} |", "|" + "---|" * (len(part) + 1),
                  "| collision | " + " | ".join(f"{e['collision_rate']:.2f}" for e in part) + " |",
                  "| mean return | " + " | ".join(f"{e['mean_return']:.1f}" for e in part) + " |", ""]
    return "\n".join(lines)


HIGHWAY_CHOICES = (("highway_choice_draw0", "80 m sensing (the defaults), draw 0 alone"),
                   ("highway_choice_draw1", "draw 1 alone"),
                   ("highway_choice_draw2", "draw 2 alone"),
                   ("highway_choice_ens3", "ensemble (minimum) of draws 0-2, margin 0"),
                   ("highway_choice_ens3_m006", "the same, margin 0.06"),
                   ("highway_choice_ens6", "**ensemble of draws 0-5, margin 0 (the default)**"),
                   ("highway_choice_ens6_s40", "ensemble of six draws trained with 40 m sensing "
                    "(`train_highway_sncbf --sensing-radius 40 --seed 0...5`), margin 0"))
"""(run folder, label): each is `highway --controllers sncbf --seed 0 --seeds 10
--episodes 6 --no-video --sncbf` the draws (`--margin` 0.06)."""

HIGHWAY_VARIANTS = (
    ("highway_variant_s40_k1_h1_current", "40 m sensing, kappa 1, one-step refinement, no "
     "pre-contact candidates or doomed-action queries, 21-24 m/s training traffic; frame at "
     "the current pose"),
    ("highway_variant_s40_k1_h1", "the same, each candidate scored in its own frame"),
    ("highway_variant_s40", "40 m sensing, the other defaults (kappa 0.3, 3-decision "
     "refinement, pre-contact candidates, doomed-action queries, 14-24 m/s training traffic)"),
    ("highway_variant_s40_h5", "the same, refinement horizon 5"),
    ("highway_variant_s40_onp60", "the same, 60 on-policy episodes per round"),
    ("highway_variant_s80", "80 m sensing, the other defaults (the shipped draw 0)"))
"""(run folder, label): each but the last is one seed-0 training (`train_highway_sncbf
--seed 0 --sensing-radius 40 ...`), deployed alone by `highway --controllers sncbf --seed 0 --seeds
5 --episodes 6 --no-video --sncbf <it>` (`--frame current` for the first; the last is the
shipped draw 0, `checkpoints/sncbf_highway_v6.pt`)."""


def highway_sncbf_rows(runs) -> str:
    """The highway SN-CBF row's collision % per vehicle count, one row per (run folder,
    label) of `runs`; every run must hold the first run's vehicle counts."""
    lines, counts = [], None
    for run, label in runs:
        table = load_json(RUNS / run / "summary.json")["table"]["sncbf"]
        if counts is None:
            counts = list(table)
            lines = ["| variant | " + " | ".join(counts) + " |", "|---" * (len(counts) + 1) + "|"]
        if set(table) != set(counts):
            raise ValueError(f"docs/runs/{run} has vehicle counts {sorted(table)}, not the "
                             f"table's {counts}: re-run it with --counts {' '.join(counts)}")
        lines.append(f"| {label} | " + " | ".join(
            f"{table[n]['mean']:.1f} ({table[n]['collisions']} of {table[n]['episodes']})"
            for n in counts) + " |")
    return "\n".join(lines) + "\n"


TABLES: dict[str, Callable[[], str]] = {
    **{f"dqn_curve_v{n}": (lambda n=n: dqn_curve(n)) for n in (6, 12, 24, 36)},
    "highway_choices": lambda: highway_sncbf_rows(HIGHWAY_CHOICES),
    "highway_variants": lambda: highway_sncbf_rows(HIGHWAY_VARIANTS),
}
"""Derived-table name -> function, merged into experiments.report_tables.DERIVED."""
