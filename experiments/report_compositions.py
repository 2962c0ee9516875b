"""The composition choice's derived tables: each candidate's SN-CBF row on the choice
episodes of the crowd benchmarks, from committed `experiments.choose_composition` runs
(docs/runs/<run>/summary.json), with the exact McNemar test against the first candidate."""
from __future__ import annotations

from typing import Callable

from experiments.report_common import RUNS, ROBOT_NAMES, load_json, fmt_p

ROUTE_RUNS = ("route_twin_crowdnav", "route_density", "route_crowdnav_variants")
"""The committed choose_composition runs of the route-field candidates (the commands are in
docs/compositions.md and each run's provenance)."""
ROUTE_CANDIDATES = (
    ("deployed", "**deployed** (no route field)"),
    ("routed", "+ route"),
    ("routed_w1", "+ route, safety weight 1"),
    ("routed_r6", "+ route priced within 6 m of the robot"),
    ("routed_r4", "+ route priced within 4 m"),
    ("routed_now", "+ route, current discs only (no look-ahead)"),
    ("routed_c3l1", "+ route, crowd cost 3, look-ahead 1 s"),
    ("routed_i02l05", "+ route, inflation 0.2 m, look-ahead 0.5 s"))
"""(candidate, label), in table order."""


def _cells(runs: tuple[str, ...]) -> dict[str, dict[str, dict]]:
    """{benchmark: {candidate: its summary}}, the first run that holds each pair."""
    out: dict[str, dict[str, dict]] = {}
    for run in runs:
        for bench, by_name in load_json(RUNS / run / "summary.json")["summary"].items():
            for name, s in by_name.items():
                out.setdefault(bench, {}).setdefault(name, s)
    return out


def route_candidates() -> str:
    """Per route candidate: the twin's failures, CrowdNav's success at 5 / 20 humans and
    time to goal at 5, and the density study's failures at 60 pedestrians by robot."""
    cells = _cells(ROUTE_RUNS)
    robots = [r for r in ROBOT_NAMES if f"failures_{r}" in cells["density"]["deployed"]]
    lines = ["| candidate | twin | CrowdNav 5 / 20 | time to goal, 5 [s] | density at 60 ("
             + " / ".join(ROBOT_NAMES[r] for r in robots) + ") |", "|---|---|---|---|---|"]
    for name, label in ROUTE_CANDIDATES:
        twin, crowd, dens = (cells[b].get(name) for b in ("twin", "crowdnav", "density"))
        lines.append(
            f"| {label} | {twin['failures'] if twin else '-'} | "
            + (f"{crowd['success_5']:.2f} / {crowd['success_20']:.2f} | "
               f"{crowd['time_to_goal_5_s']:.2f}" if crowd else "- | -") + " | "
            + (f"{dens['failures']} (" + " / ".join(str(dens[f'failures_{r}']) for r in robots)
               + ")" if dens else "-") + " |")
    return "\n".join(lines) + "\n"


def route_candidates_paired() -> str:
    """Each candidate against deployed on the same episodes of each benchmark: failures,
    the discordant episodes and the exact McNemar p."""
    cells = _cells(ROUTE_RUNS)
    lines = ["| candidate | benchmark | failures (deployed's) | only the candidate fails | "
             "only deployed fails | p |", "|---|---|---|---|---|---|"]
    for name, label in ROUTE_CANDIDATES[1:]:
        for bench in ("twin", "crowdnav", "density"):
            s = cells[bench].get(name)
            if s is None:
                continue
            v = s["vs_first"]
            lines.append(f"| {label} | {bench} | {s['failures']} of {s['episodes']} "
                         f"({cells[bench]['deployed']['failures']}) | {v['only_first_fails']} | "
                         f"{v['only_second_fails']} | {fmt_p(v['exact_mcnemar_p'])} |")
    return "\n".join(lines) + "\n"


TABLES: dict[str, Callable[[], str]] = {
    "route_candidates": route_candidates,
    "route_candidates_paired": route_candidates_paired,
}
"""Derived-table name -> function, merged into experiments.report_tables.DERIVED."""
