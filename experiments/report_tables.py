"""Tables derived from committed result files, for `experiments.report`'s `derived` blocks.

    <!-- report derived:NAME -->

`DERIVED` maps NAME to a function () -> markdown that reads only committed files
(docs/runs/<run>/ and checkpoints/), so a page's table and the files it summarises cannot
disagree. The speed benchmarks' tables live in experiments.report_performance, the tables
of the code's own settings (robots, compositions) in experiments.report_settings, the
hardware twin's choice tables in experiments.report_twin, the composition choice's in
experiments.report_compositions.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Callable

import numpy as np

from experiments.report_common import RUNS, ROBOT_NAMES, run_episodes, load_json, fmt_p, discordant
from experiments.report_compositions import TABLES as COMPOSITION_TABLES
from experiments.report_highway import TABLES as HIGHWAY_TABLES
from experiments.report_performance import TABLES as PERFORMANCE_TABLES
from experiments.report_settings import TABLES as SETTINGS_TABLES
from experiments.report_twin import TABLES as TWIN_TABLES, TWIN_BARRIERS
from sncbf_mj.common.paths import CHECKPOINTS, REPO_DIR
from sncbf_mj.evaluation.stats import exact_mcnemar

def failure_pairs(run: str, reference: str, others: dict[str, str]) -> str:
    """Per robot: `reference`'s failures, each other controller's failures and the exact
    McNemar p against `reference`, paired by (seed, episode) at every density of `run`.
    A failure is any outcome but "goal"; "c + t" splits collisions from the rest when a
    controller has both."""
    rows = run_episodes(run)
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    names = {reference: "SN-CBF", **others}
    head = "| robot | episodes | " + " | ".join(names.values()) + " |"
    lines = [head, "|" + "---|" * (len(names) + 2)]
    for robot in robots:
        by = {}
        for r in rows:
            if r["robot"] == robot and r["controller"] in names:
                key = (r["pedestrians"], r["seed"], r["episode"])
                by.setdefault(key, {})[r["controller"]] = r["outcome"]
        shared = [v for v in by.values() if len(v) == len(names)]
        if not shared:
            raise ValueError(f"docs/runs/{run}: no episode of {robot} has every row {list(names)}")
        cells = []
        for name in names:
            out = [v[name] for v in shared]
            fails = sum(o != "goal" for o in out)
            hits = sum(o == "collision" for o in out)
            cell = f"{fails}" if hits in (0, fails) else f"{hits} + {fails - hits}"
            if name != reference:
                failed = [{i: v[row] != "goal" for i, v in enumerate(shared)}
                          for row in (reference, name)]
                cell += f" (p = {fmt_p(exact_mcnemar(*discordant(*failed)))})"
            cells.append(cell)
        lines.append(f"| {ROBOT_NAMES.get(robot, robot)} | {len(shared)} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def baselines_training_density() -> str:
    return failure_pairs("density_training", "sncbf",
                         {"bmacbf": "B-MA-CBF", "spfm": "S-PFM", "gpfm [analytic]": "G-PFM [analytic]",
                          "smpc d3 b32": "S-MPC d3 b32", "nominal": "nominal",
                          "floor (privileged)": "floor (privileged)"})


def baselines_close_cells() -> str:
    return failure_pairs("close_cells", "sncbf", {"bmacbf": "B-MA-CBF"})


def baselines_draws() -> str:
    """SN-CBF against B-MA-CBF over three training draws of each (double integrator, the
    same episodes): failures per draw, mean ± std over draws, pooled McNemar."""
    import numpy as np

    lines = ["| draw | episodes | SN-CBF failures | B-MA-CBF failures | exact McNemar p |",
             "|---|---|---|---|---|"]
    counts, pooled = [], [0, 0]
    for draw, run in enumerate(("close_cells", "close_cells_draw1", "close_cells_draw2")):
        fail = {}
        for r in run_episodes(run):
            if r["robot"] == "double_integrator":
                fail.setdefault((r["seed"], r["episode"]), {})[r["controller"]] = r["outcome"] != "goal"
        pairs = [v for v in fail.values() if len(v) == 2]
        a, b = sum(v["sncbf"] for v in pairs), sum(v["bmacbf"] for v in pairs)
        only_a, only_b = discordant(*({i: v[row] for i, v in enumerate(pairs)}
                                      for row in ("sncbf", "bmacbf")))
        pooled[0] += only_a
        pooled[1] += only_b
        counts.append((a, b))
        lines.append(f"| {draw}{' (shipped)' if draw == 0 else ''} | {len(pairs)} | {a} | {b} | "
                     f"{fmt_p(exact_mcnemar(only_a, only_b))} |")
    c = np.array(counts, float)
    lines.append(f"| mean ± std | | {c[:, 0].mean():.2f} ± {c[:, 0].std(ddof=1):.2f} | "
                 f"{c[:, 1].mean():.2f} ± {c[:, 1].std(ddof=1):.2f} | "
                 f"{fmt_p(exact_mcnemar(*pooled))} (pooled, {pooled[0]} vs {pooled[1]} discordant) |")
    return "\n".join(lines) + "\n"


def dynamics_accuracy() -> str:
    """Held-out open-loop errors stored in each shipped dynamics checkpoint."""
    import torch  # heavy; only this table needs it

    lines = ["| robot | 1-step position median | 10-step position median / p90 | "
             "10-step heading median | 10-step speed median |", "|---|---|---|---|---|"]
    for robot in ("single_integrator", "double_integrator", "dubins", "car", "holonomic"):
        path = CHECKPOINTS / f"dynamics_{robot}.pt"
        if not path.is_file():
            raise ValueError(f"no {path.relative_to(REPO_DIR)}")
        acc = {a["horizon_steps"]: a for a in
               torch.load(path, map_location="cpu", weights_only=False)["extra"]["accuracy"]}
        one, ten = acc[1], acc[10]
        heading = "-" if ten["heading_rad_median"] == 0 else f"{ten['heading_rad_median']:.3f} rad"
        lines.append(f"| {ROBOT_NAMES[robot]} | {1e3 * one['position_m_median']:.1f} mm | "
                     f"{1e2 * ten['position_m_median']:.1f} cm / {1e2 * ten['position_m_p90']:.1f} cm"
                     f" | {heading} | {ten['speed_mps_median']:.3f} m/s |")
    return "\n".join(lines) + "\n"


def reliability_soak() -> str:
    lines = ["| robot | simulated | episodes | goals | non-finite | flips | left arena | "
             "contact steps | MuJoCo warnings | step [ms], drift | decision mean / p99 [ms], drift |",
             "|" + "---|" * 11]
    for robot in ("car", "dubins", "single_integrator", "double_integrator"):
        for row in load_json(RUNS / "reliability" / f"soak_600_sncbf_{robot}.json")["rows"]:
            warnings = ", ".join(f"{k} {v}" for k, v in row["mujoco_warnings"].items()) or "none"
            lines.append(
                f"| {ROBOT_NAMES[robot]} | {row['simulated_s']:,.0f} s | {row['episodes']} | "
                f"{row['goals']} | {row['non_finite']} | {row['flips']} | {row['left_arena']} | "
                f"{row['contact_steps']} | {warnings} | {row['step_ms_mean']:.1f}, "
                f"{row['drift_last_over_first']:.2f} | {row['decide_ms_mean']:.1f} / "
                f"{row['decide_ms_p99']:.1f}, {row['decide_drift_last_over_first']:.2f} |")
    return "\n".join(lines) + "\n"


def reliability_faults() -> str:
    d = load_json(RUNS / "reliability" / "faults.json")
    sweep, kills = d["sweep"], d["sweep"]["kills"]
    before = sum(k["killed"] and k["jobs_done"] == 0 for k in kills)
    mid = sum(k["killed"] and 0 < k["jobs_done"] and not k["run_folder_existed"] for k in kills)
    after = len(kills) - before - mid
    train = d["training"]
    lines = ["| fault | runs | result |", "|---|---|---|",
             f"| sweep SIGKILLed at a uniform moment ({sweep['jobs']} jobs, "
             f"{sweep['uninterrupted_s']:.1f} s uninterrupted) | {len(kills)}: {before} before any "
             f"job, {mid} mid-sweep, {after} after the commit | resumed `episodes.csv` "
             f"byte-identical: {sum(k['identical'] for k in kills)} of {len(kills)}; hidden "
             f"folders left after resume: {sum(k['hidden_left_after_resume'] for k in kills)} |",
             f"| `train_sncbf` SIGKILLed and resumed ({train['uninterrupted_s']:.0f} s "
             f"uninterrupted) | {sum(k['killed'] for k in train['kills'])} kills at "
             + ", ".join(f"{k['delay_s']:.1f}" for k in train["kills"]) + " s | weights digest "
             f"equal to the uninterrupted run's: {'yes' if train['identical_weights'] else 'no'} |"]
    disk = d["full_disk"]
    if disk.get("run"):
        lines.append(f"| a full disk (tmpfs) | 1 | exit status {disk['exit_status']}, one-line "
                     f"error: {'yes' if disk['one_line_error'] else 'no'}; earlier files "
                     f"intact: {disk['files_checked'] if disk['earlier_files_intact'] else 'no'} "
                     f"of {disk['files_checked']} |")
    return "\n".join(lines) + "\n"


def barrier_test_curve(run: str) -> str:
    """A barrier training's deployed tests (train_sncbf --test-every): the failure rate and
    forward invariance after each tested epoch and each refinement round, from the
    training report committed in docs/runs/<run>/report.json."""
    curve = load_json(RUNS / run / "report.json")["test_curve"]
    heads = [str(t["epoch"]) if t["phase"] == "initial" else t["phase"].replace("refine", "refine ")
             for t in curve]
    return "\n".join([
        "| after epoch | " + " | ".join(heads) + " |", "|---" * (len(curve) + 1) + "|",
        "| failure rate | " + " | ".join(f"{t['failure_rate']:.2f}" for t in curve) + " |",
        "| forward invariance | " + " | ".join(f"{t['forward_invariance']:.3f}" for t in curve)
        + " |"]) + "\n"


def density_calibration() -> str:
    """Every committed calibration run (docs/runs/calibration_*/, experiments.calibrate_density):
    per candidate scene and robot, the nominal's failures at its lowest density and the
    floor's at each density it reached (failures / episodes)."""
    lines = ["| scene | robot | nominal (failures / episodes at N) | floor (privileged) | both criteria hold at the N run |",
             "|---|---|---|---|---|"]
    runs = sorted(RUNS.glob("calibration_*/summary.json"))
    if not runs:
        raise ValueError("no committed docs/runs/calibration_*/summary.json")
    cell = lambda n, c: f"{n}: {round(c['failure_rate'] * c['episodes'])}/{c['episodes']}"
    for path in runs:
        d = load_json(path)
        floor = d["args"].get("floor") or ""
        for r in d["results"]:
            nominal = ", ".join(cell(n, c) for n, c in r["nominal"].items()) or "-"
            floors = ", ".join(cell(n, c) for n, c in sorted(r["floor"].items(),
                                                            key=lambda kv: int(kv[0]))) or "-"
            lines.append(f"| {r['scene_name']}{' (floor ' + floor + ')' if floor else ''} | "
                         f"{ROBOT_NAMES.get(r['robot'], r['robot'])} | {nominal} | {floors} | "
                         f"{'yes' if r['qualifies'] else 'no'} |")
    return "\n".join(lines) + "\n"


APPROACH_CAP_RUNS = (("twin's room, 6 pedestrians", "twin_choice_deployed_ens", "twin_choice_cap64",
                      ("seed", "episode"), ()),
                     ("density study", "density_choice_cap128", "density_choice_cap64",
                      ("seed", "episode"), ("robot", "pedestrians")),
                     ("CrowdNav validation", "crowdnav_val_cap128", "crowdnav_val_cap64",
                      ("case",), ("humans",)))
"""(study, run with the cap of 128, run with 64 (deployed), episode key, cell key) for
`approach_cap_choice`: the sncbf row on the choice episodes with at most 128 or 64
admitted candidates getting goal-approach plans (ApproachConfig.candidates)."""


def approach_cap_choice() -> str:
    """Failures of the sncbf row with goal-approach plans for at most 128 and 64 (deployed)
    candidates on the same choice episodes, per cell, with the exact McNemar p and the
    count of episodes that end identically (outcome and time)."""
    lines = ["| study | cell | episodes | failures, cap 128 | failures, cap 64 | exact McNemar p | "
             "identical episodes |", "|---|---|---|---|---|---|---|"]
    for study, base, other, key, cell in APPROACH_CAP_RUNS:
        runs = [{tuple(r[k] for k in cell + key): r for r in run_episodes(run)
                 if r["controller"] == "sncbf"} for run in (base, other)]
        for c in sorted({k[:len(cell)] for k in runs[0]}, key=lambda c: tuple(map(_order, c))):
            keys = sorted(k for k in runs[0] if k[:len(cell)] == c and k in runs[1])
            failed = [{k: run[k]["success"] != "True" for k in keys} for run in runs]
            same = sum(runs[0][k]["outcome"] == runs[1][k]["outcome"]
                       and runs[0][k]["time"] == runs[1][k]["time"] for k in keys)
            label = ", ".join(f"{name} {ROBOT_NAMES.get(v, v)}" if name != "robot" else
                              ROBOT_NAMES.get(v, v) for name, v in zip(cell, c)) or "-"
            lines.append(f"| {study} | {label} | {len(keys)} | {sum(failed[0].values())} | "
                         f"{sum(failed[1].values())} | {fmt_p(exact_mcnemar(*discordant(*failed)))} | "
                         f"{same} |")
    return "\n".join(lines) + "\n"


def _order(value: str):
    return (0, int(value), "") if value.isdigit() else (1, 0, value)


def _monitor_rows(run_dir: Path) -> list[tuple[float, int, bool]]:
    """(wall time, episode length, success) of every SB3 Monitor row in run_dir."""
    rows = []
    for f in sorted(run_dir.glob("monitor_*.monitor.csv")):
        lines = f.read_text().splitlines()
        t_start = json.loads(lines[0].lstrip("#"))["t_start"]
        for rec in csv.DictReader(lines[1:]):
            rows.append((t_start + float(rec["t"]), int(float(rec["l"])), rec["is_success"] == "True"))
    return sorted(rows)


def _training_success(run: Path):
    """(cumulative environment steps at each training episode's end, its success), in the
    order the episodes ended, from a PPO run folder's Monitor files."""
    rows = _monitor_rows(run)
    steps = np.cumsum([length for _, length, _ in rows])
    return steps, np.array([ok for _, _, ok in rows])


def _window(steps: np.ndarray, ok: np.ndarray, lo: int, hi: int) -> float:
    """Success over the training episodes that ended within steps (lo, hi]."""
    return float(ok[(steps > lo) & (steps <= hi)].mean())


def _ppo_row(name: str) -> str:
    """One PPO run's row: training success by 500k steps, its last 1M by 100k, and its
    evaluation, from its committed folder checkpoints/runs/<name>/ (Monitor files and
    report.json)."""
    run = CHECKPOINTS / "runs" / name
    report = load_json(run / "report.json")
    steps, ok = _training_success(run)
    end = int(steps[-1])
    halves = [_window(steps, ok, lo, lo + 500_000) for lo in range(0, end, 500_000)]
    last = [_window(steps, ok, lo, lo + 100_000) for lo in range(end - 1_000_000, end, 100_000)]
    ev = report["evaluation"]
    return (f"| {report['config']['robot']} | {report['timesteps'] / 1e6:.2f}M"
            f"{', complete' if report['complete'] else ''} ({report['segments']} segments, "
            f"{report['wall_s'] / 60:.0f} min) | " + ", ".join(f"{v:.2f}" for v in halves)
            + f" | {min(last):.3f}-{max(last):.3f} (mean {sum(last) / len(last):.3f}) | "
            f"{_evaluation_cell(ev)} |")


def ppo_observation_choice(runs: tuple[tuple[str, str, int], ...],
                           window: int = 150_000) -> str:
    """The observation and curriculum choice: for each (run folder in checkpoints/runs/,
    what differs from the shipped settings, its budget in steps) run, its training success
    by `window` steps up to the longest budget ("-" past its own), and its evaluation."""
    edges = range(0, max(r[2] for r in runs), window)
    lines = ["| run | differs from the shipped settings | "
             + " | ".join(f"success {lo // 1000}k-{(lo + window) // 1000}k" for lo in edges)
             + " | evaluation failure rate |", "|---|---|" + "---|" * len(edges) + "---|"]
    for name, differs, budget in runs:
        run = CHECKPOINTS / "runs" / name
        report = load_json(run / "report.json")
        if report["timesteps"] < budget:
            raise ValueError(f"checkpoints/runs/{name} ran {report['timesteps']:,} steps, "
                             f"short of its budget {budget:,}")
        steps, ok = _training_success(run)
        cells = [f"{_window(steps, ok, lo, lo + window):.2f}" if lo < budget else "-"
                 for lo in edges]
        lines.append(f"| `{name}` | {differs} | " + " | ".join(cells) + " | "
                     + _evaluation_cell(report["evaluation"]) + " |")
    return "\n".join(lines) + "\n"


def _evaluation_cell(ev: dict, collisions: bool = False) -> str:
    """A PPO evaluation's failure rate (mean ± std over seeds), its goals (and collisions)."""
    hits = f"; {ev['collisions']['mean'] * ev['seeds']:.0f} collisions" if collisions else ""
    return (f"{ev['failure_rate']['mean']:.2f} ± {ev['failure_rate']['std']:.2f} "
            f"({ev['successes']['mean'] * ev['seeds']:.0f} of {ev['episodes']} reach the goal{hits})")


def ppo_runs(names: tuple[str, ...]) -> str:
    """The PPO runs' table, one row per committed run folder (`_ppo_row`)."""
    return "\n".join(["| run | steps | training success by 500k | the last 1M by 100k | "
                      "evaluation failure rate |", "|---|---|---|---|---|",
                      *map(_ppo_row, names), ""])


def ppo_shipped(robots: tuple[str, ...]) -> str:
    """The shipped PPO policies (checkpoints/ppo_<robot>_crossing_p6.zip), from the
    metadata member each carries: steps, segments, wall time and its evaluation."""
    from sncbf_mj.controllers.ppo_policy import ppo_metadata

    lines = ["| policy | steps | segments | wall | evaluation failure rate |", "|---|---|---|---|---|"]
    for robot in robots:
        name = f"ppo_{robot}_crossing_p6.zip"
        meta = ppo_metadata(CHECKPOINTS / name, robot)
        ev = meta["evaluation"]
        lines.append(f"| `{name}` | {meta['timesteps'] / 1e6:.2f}M"
                     f"{', complete' if meta['complete'] else ''} | {meta['segments']} | "
                     f"{meta['wall_s'] / 60:.0f} min | {_evaluation_cell(ev, collisions=True)} |")
    return "\n".join(lines) + "\n"


def _deployed_test(t: dict | None) -> str:
    if not t:
        return "-"
    return f"{t['failure_rate']:.2f} / {t['forward_invariance']:.4f} / {t['empty_per_100']:.2f}"


def barrier_training(checkpoints: tuple[tuple[str, str | Path], ...]) -> str:
    """Each (label, checkpoint name in checkpoints/ or path) barrier's training report, stored in the checkpoint
    (`extra`): held-out quality before and after refinement, new unsafe samples per
    refinement round, the wall time, and its deployed test (failure rate, the set's forward
    invariance, empty feasible sets per 100 decisions; "-" for reports without one)."""
    import torch  # heavy; only the checkpoint tables need it

    lines = ["| barrier | pairs (unsafe) | safe acc. before / after refinement | unsafe acc. "
             "before / after | CBF-violating after | new unsafe per round | wall | "
             "deployed test: failures / invariance / empty per 100 |", "|" + "---|" * 8]
    for label, name in checkpoints:
        path = name if isinstance(name, Path) else CHECKPOINTS / f"{name}.pt"
        if not path.is_file():
            raise ValueError(f"no {path.relative_to(REPO_DIR)}")
        e = torch.load(path, map_location="cpu", weights_only=False)["extra"]
        pairs, before, after = (e["class_balance"]["all"], e["quality_before_refinement"],
                                e["quality_after_refinement"])
        rounds = ", ".join(str(r["new_unsafe"]) for r in e["refinement"])
        lines.append(f"| {label} | {pairs['pairs']:,} ({pairs['unsafe']:,}, "
                     f"{pairs['unsafe_fraction']:.1%}) | {before['safe_accuracy']:.3f} / "
                     f"{after['safe_accuracy']:.3f} | {before['unsafe_accuracy']:.3f} / "
                     f"{after['unsafe_accuracy']:.3f} | {after['cbf_violation_fraction']:.1%} | "
                     f"{rounds} | {e['wall_s']:,.0f} s | {_deployed_test(e.get('deployed_test'))} |")
    return "\n".join(lines) + "\n"


DERIVED: dict[str, Callable[[], str]] = {
    "baselines_training_density": baselines_training_density,
    "baselines_close_cells": baselines_close_cells,
    "baselines_draws": baselines_draws,
    "dynamics_accuracy": dynamics_accuracy,
    "reliability_soak": reliability_soak,
    "reliability_faults": reliability_faults,
    "twin_members": lambda: barrier_training(tuple(
        (f"seed {seed}", "sncbf_car_p2" + (f"_s{seed}" if seed else "")) for seed in range(3))),
    "twin_draw_members": lambda: barrier_training(tuple(
        (f"draw {ts}, seed {ts + k}", RUNS / f"twin_train_draw_ts{ts}" / "checkpoints" /
         f"sncbf_car_p2_s{ts + k}.pt") for ts in (10, 20, 30) for k in range(3))),
    "twin_lever_members": lambda: barrier_training(tuple(
        (label, "sncbf_car_p2" + ("" if name == "shipped" else f"_{name}"))
        for name, label in TWIN_BARRIERS)),
    "twin_backup_members": lambda: barrier_training(tuple(
        (f"on-policy backup{rule}, seed {seed}",
         f"sncbf_car_p2_decbackup_onp{tag}" + (f"_s{seed}" if seed else ""))
        for tag, rule in (("", ""), ("m", " (margin rule)")) for seed in range(3))),
    "twin_room_members": lambda: barrier_training(tuple(
        (f"the 5 m room, seed {seed}", "sncbf_car_p2_room25_onp" + (f"_s{seed}" if seed else ""))
        for seed in range(3))),
    "density_barriers": lambda: barrier_training(tuple(
        (ROBOT_NAMES[robot], f"sncbf_{robot}_crossing_p6")
        for robot in ("single_integrator", "double_integrator", "dubins", "car"))),
    "density_calibration": density_calibration,
    "approach_cap_choice": approach_cap_choice,
    "density_test_curve": lambda: barrier_test_curve("density_test_curve"),
    "ppo_runs": lambda: ppo_runs(("car_dsrnn_5m", "dubins_dsrnn_5m")),
    "ppo_shipped": lambda: ppo_shipped(("car", "dubins")),
    "ppo_observation_choice": lambda: ppo_observation_choice((
        ("car_obs_shipped", "nothing: pedestrians within 5 m, a 150k warm-up", 450_000),
        ("car_obs_every", "every pedestrian observed (`--sensing-radius 100`)", 450_000),
        ("car_obs_nowarmup", "no warm-up: among 6 from the start (`--warmup-timesteps 0`)",
         450_000),
        ("car_obs_probe", "no pedestrians (a probe: `--pedestrians 0 --warmup-timesteps 0`)",
         150_000))),
    **PERFORMANCE_TABLES,
    **SETTINGS_TABLES,
    **TWIN_TABLES,
    **COMPOSITION_TABLES,
    **HIGHWAY_TABLES,
}


def derived_table(name: str) -> str:
    if name not in DERIVED:
        raise ValueError(f"unknown derived table {name!r}; registered: {sorted(DERIVED)}")
    return DERIVED[name]()
