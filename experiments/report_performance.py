"""The speed benchmarks' tables, computed from their committed JSON in docs/runs/performance/.

Each benchmark writes its JSON there with `--out docs/runs/performance/<name>.json`
(docs/performance.md lists the commands); each function here renders one as markdown
and names the commit it was measured at, so docs/performance.md shows what was run.
"""
from __future__ import annotations

import json
from sncbf_mj.common.paths import REPO_DIR

PERFORMANCE = REPO_DIR / "docs" / "runs" / "performance"
ROBOT_NAMES = {"car": "car", "dubins": "Dubins", "single_integrator": "single integrator",
               "double_integrator": "double integrator"}


def _load(name: str) -> dict:
    path = PERFORMANCE / f"{name}.json"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing: run the benchmark with --out {path} "
                                "(docs/performance.md, 'Reproduce')")
    return json.loads(path.read_text())


def _measured(d: dict) -> str:
    return f"\nMeasured at commit `{d['git'][:12]}`.\n"


def sim_step() -> str:
    """The crowd world's control step against its raw parts (benchmarks.sim_step)."""
    d = _load("sim_step")
    lines = ["| pedestrians | full step [ms] | ORCA do_step [ms] | mj_step x 20 [ms] | "
             "binding I/O [ms] | full / raw | full / (raw + I/O) |", "|---|---|---|---|---|---|---|"]
    for r in d["rows"]:
        lines.append(f"| {r['pedestrians']} | {r['full_step_ms']:.2f} | {r['orca_do_step_ms']:.2f} | "
                     f"{r['mj_step_x_substeps_ms']:.2f} | {r['orca_binding_io_ms']:.2f} | "
                     f"{r['ratio_full_to_raw']:.2f} | {r['ratio_full_to_raw_plus_io']:.2f} |")
    return "\n".join(lines) + "\n" + _measured(d)


def _pair(d: dict, key: str) -> str:
    return f"{d[key + '_p50_ms']:.1f} / {d[key + '_p99_ms']:.1f}"


def controller_twin_rule() -> str:
    """The deployed composition against the paper's step (benchmarks.controller_step --twin-rule)."""
    d = _load("controller_step_twin_rule")
    room, dense = d["twin_rule"], d["twin_rule"]["dense"]
    lines = ["| setting | decisions | deployed p50 / p99 [ms] | paper's step p50 / p99 [ms] | "
             "ratio of p50s |", "|---|---|---|---|---|"]
    for part, label in (("cruising", "cruising"),
                        ("approach", "within the approach radius of the goal")):
        if f"twin_{part}_p50_ms" not in room:
            continue
        count = (room["within_approach_radius"] if part == "approach"
                 else room["decisions"] - room["within_approach_radius"])
        lines.append(f"| twin's room, l = 128, {label} | {count} | "
                     f"{_pair(room, 'twin_' + part)} | {_pair(room, 'paper_' + part)} | "
                     f"{room[f'twin_{part}_p50_ms'] / room[f'paper_{part}_p50_ms']:.1f} |")
    for part, label in (("cruising", "cruising"), ("approach", "goal 1 m ahead")):
        lines.append(f"| {dense['pedestrians']} pedestrians, l = {dense['candidates']}, "
                     f"{dense['members']} members, {label} | {dense['decisions']} | "
                     f"{_pair(dense, 'twin_' + part)} | {_pair(dense, 'paper_' + part)} | "
                     f"{dense[f'ratio_p50_{part}_twin_to_paper']:.1f} |")
    lines.append(f"| the same, goal 1 m ahead, full-length plans (no early end) | "
                 f"{dense['decisions']} | {_pair(dense, 'twin_approach_full_plans')} | - | "
                 f"early end / full {dense['ratio_p50_approach_early_to_full']:.2f} |")
    return "\n".join(lines) + "\n" + _measured(d)


def controller_density() -> str:
    """SN-CBF at the density study's densest setting (benchmarks.controller_step --density-only)."""
    d = _load("controller_step_density")
    lines = ["| robot | sensing radius [m] | sensed pedestrians (mean) | paper's step p50 / p99 [ms] | "
             "study's rule p50 / p99 [ms] |", "|---|---|---|---|---|"]
    for r in d["density_rows"]:
        lines.append(f"| {ROBOT_NAMES.get(r['robot'], r['robot'])} | {r['sensing_radius_m']:.1f} | "
                     f"{r['sensed_mean']:.1f} | {_pair(r, 'step')} | {_pair(r, 'study_rule')} |")
    return "\n".join(lines) + "\n" + _measured(d)


def highway_step() -> str:
    """One 1 s highway decision here against highway-env's highway-v0 (benchmarks.highway_step)."""
    d = _load("highway_step")
    lines = ["| vehicles | ours [ms] | highway-env [ms] | speed-up | decisions timed |",
             "|---|---|---|---|---|"]
    for r in d["rows"]:
        lines.append(f"| {r['vehicles']} | {r['ours_ms']:.1f} | {r['highway_env_ms']:.1f} | "
                     f"{r['speedup']:.1f}x | {r['decisions']} |")
    return "\n".join(lines) + "\n" + _measured(d)


def render_fps() -> str:
    """The twin's video frame rate at 640x480 (benchmarks.render_fps)."""
    d = _load("render_fps")
    labels = {"bare": "bare scene", "path_goal_text": "with path, goal and text",
              "full": "with the barrier's level sets too (the video's frame)"}
    bare = d["fps"]["bare"]
    lines = ["| frame | fps | of bare |", "|---|---|---|"]
    for mode, fps in d["fps"].items():
        lines.append(f"| {labels.get(mode, mode)} | {fps:.1f} | {fps / bare:.2f} |")
    return "\n".join(lines) + "\n" + _measured(d)


TABLES = {"sim_step": sim_step, "controller_twin_rule": controller_twin_rule,
          "controller_density": controller_density, "highway_step": highway_step,
          "render_fps": render_fps}
"""Derived-table name -> function, merged into experiments.report_tables.DERIVED."""

