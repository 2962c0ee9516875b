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


def _table(d: dict, header: list[str], rows: list[list[str]]) -> str:
    """A markdown table of `rows` under `header`, and the commit `d` was measured at."""
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return "\n".join(lines) + f"\n\nMeasured at commit `{d['git'][:12]}`.\n"


def sim_step() -> str:
    """The crowd world's control step against its raw parts (benchmarks.sim_step)."""
    d = _load("sim_step")
    return _table(d, ["pedestrians", "full step [ms]", "ORCA do_step [ms]", "mj_step x 20 [ms]",
                      "binding I/O [ms]", "full / raw", "full / (raw + I/O)"],
                  [[str(r["pedestrians"])] + [f"{r[k]:.2f}" for k in (
                      "full_step_ms", "orca_do_step_ms", "mj_step_x_substeps_ms",
                      "orca_binding_io_ms", "ratio_full_to_raw", "ratio_full_to_raw_plus_io")]
                   for r in d["rows"]])


def _pair(d: dict, key: str) -> str:
    return f"{d[key + '_p50_ms']:.1f} / {d[key + '_p99_ms']:.1f}"


def controller_twin_rule() -> str:
    """The deployed composition against the paper's step (benchmarks.controller_step --twin-rule)."""
    d = _load("controller_step_twin_rule")
    room, dense = d["twin_rule"], d["twin_rule"]["dense"]
    rows = []
    for part, label in (("cruising", "cruising"),
                        ("approach", "within the approach radius of the goal")):
        if f"twin_{part}_p50_ms" not in room:
            continue
        count = (room["within_approach_radius"] if part == "approach"
                 else room["decisions"] - room["within_approach_radius"])
        rows.append([f"twin's room, l = 128, {label}", str(count), _pair(room, "twin_" + part),
                     _pair(room, "paper_" + part),
                     f"{room[f'twin_{part}_p50_ms'] / room[f'paper_{part}_p50_ms']:.1f}"])
    for part, label in (("cruising", "cruising"), ("approach", "goal 1 m ahead")):
        rows.append([f"{dense['pedestrians']} pedestrians, l = {dense['candidates']}, "
                     f"{dense['members']} members, {label}", str(dense["decisions"]),
                     _pair(dense, "twin_" + part), _pair(dense, "paper_" + part),
                     f"{dense[f'ratio_p50_{part}_twin_to_paper']:.1f}"])
    rows.append(["the same, goal 1 m ahead, full-length plans (no early end)",
                 str(dense["decisions"]), _pair(dense, "twin_approach_full_plans"), "-",
                 f"early end / full {dense['ratio_p50_approach_early_to_full']:.2f}"])
    return _table(d, ["setting", "decisions", "deployed p50 / p99 [ms]",
                      "paper's step p50 / p99 [ms]", "ratio of p50s"], rows)


def controller_density() -> str:
    """SN-CBF at the density study's densest setting (benchmarks.controller_step --density-only)."""
    d = _load("controller_step_density")
    return _table(d, ["robot", "sensing radius [m]", "sensed pedestrians (mean)",
                      "paper's step p50 / p99 [ms]", "study's rule p50 / p99 [ms]",
                      "goal 1 m ahead: paper's step p50 / p99 [ms]",
                      "goal 1 m ahead: study's rule p50 / p99 [ms]",
                      "ratio of p50s, cruising / goal 1 m ahead"],
                  [[ROBOT_NAMES.get(r["robot"], r["robot"]), f"{r['sensing_radius_m']:.1f}",
                    f"{r['sensed_mean']:.1f}", _pair(r, "step"), _pair(r, "study_rule"),
                    _pair(r, "step_approach"), _pair(r, "study_rule_approach"),
                    f"{r['ratio_p50_cruising_rule_to_step']:.1f} / "
                    f"{r['ratio_p50_approach_rule_to_step']:.1f}"]
                   for r in d["density_rows"]])


def controller_density_caps() -> str:
    """The study's rule near the goal with fewer candidates getting goal-approach plans
    (benchmarks.controller_step --density-only --approach-caps N ...)."""
    d = _load("controller_step_density")
    caps = sorted({int(k[len("study_rule_cap"):].split("_")[0]) for r in d["density_rows"]
                   for k in r if k.startswith("study_rule_cap")}, reverse=True)
    if not caps:
        raise ValueError("controller_step_density.json has no --approach-caps rows; run "
                         "`python -m benchmarks.controller_step --density-only --approach-caps 128`")
    deployed = d["deployed_approach_candidates"]
    return _table(d, ["robot", f"goal 1 m ahead: deployed (at most {deployed}) p50 / p99 [ms]",
                      *[f"goal 1 m ahead: at most {c} p50 / p99 [ms]" for c in caps]],
                  [[ROBOT_NAMES.get(r["robot"], r["robot"]), _pair(r, "study_rule_approach"),
                    *[_pair(r, f"study_rule_cap{c}_approach") for c in caps]]
                   for r in d["density_rows"]])


def highway_step() -> str:
    """One 1 s highway decision here against highway-env's highway-v0 (benchmarks.highway_step)."""
    d = _load("highway_step")
    return _table(d, ["vehicles", "ours [ms]", "highway-env [ms]", "speed-up", "decisions timed"],
                  [[str(r["vehicles"]), f"{r['ours_ms']:.1f}", f"{r['highway_env_ms']:.1f}",
                    f"{r['speedup']:.1f}x", str(r["decisions"])] for r in d["rows"]])


def render_fps() -> str:
    """The twin's video frame rate at 640x480 (benchmarks.render_fps)."""
    d = _load("render_fps")
    labels = {"bare": "bare scene", "path_goal_text": "with path, goal and text",
              "full": "with the barrier's level sets too (the video's frame)"}
    bare = d["fps"]["bare"]
    return _table(d, ["frame", "fps", "of bare"],
                  [[labels.get(mode, mode), f"{fps:.1f}", f"{fps / bare:.2f}"]
                   for mode, fps in d["fps"].items()])


def dynamics_predict() -> str:
    """One learned-dynamics batch against its first layer alone (benchmarks.dynamics_predict)."""
    d = _load("dynamics_predict")
    return _table(d, ["candidates", "predict p50 / p99 [ms]", "first layer p50 [ms]",
                      "predict / first layer"],
                  [[str(r["candidates"]), f"{r['predict_p50_ms']:.2f} / {r['predict_p99_ms']:.2f}",
                    f"{r['first_layer_p50_ms']:.3f}", f"{r['ratio_to_first_layer']:.1f}"]
                   for r in d["rows"]])


def sweep_scaling() -> str:
    """The same sub-grid with 1 and 2 workers on both executors (benchmarks.sweep_scaling)."""
    d = _load("sweep_scaling")
    w, s = d["wall_s"], d["speedup_2_workers"]
    return _table(d, ["executor", "1 worker [s]", "2 workers [s]", "speed-up (goal >= 1.8)",
                      "rows identical on all four runs"],
                  [[e, f"{w[e + '_1']:.1f}", f"{w[e + '_2']:.1f}", f"{s[e]:.2f}x",
                    "yes" if d["rows_identical"] else "no"] for e in ("local", "ray")])


def ppo_throughput() -> str:
    """PPO's environment steps per second and where the time goes (benchmarks.ppo_throughput)."""
    d = _load("ppo_throughput")
    a, alone, inproc, sub = d["args"], d["env_alone"], d["ppo_in_process"], d["ppo_subprocess"]
    return _table(d, ["run", "steps/s", "scenario", "observation", "SB3"],
                  [["env alone (random actions)", f"{alone['steps_per_s']:.0f}",
                    f"{alone['share_scenario']:.0%}", f"{alone['share_observation']:.0%}", "-"],
                   [f"PPO, {a['envs']} envs in-process", f"{inproc['steps_per_s']:.0f}",
                    f"{inproc['share_scenario']:.0%}", f"{inproc['share_observation']:.0%}",
                    f"{inproc['share_sb3']:.0%}"],
                   [f"PPO, {a['envs']} SubprocVecEnv workers", f"{sub['steps_per_s']:.0f} "
                    f"({d['subprocess_over_in_process']:.2f}x in-process)", "-", "-", "-"]])


def controller_standard() -> str:
    """One SN-CBF step against its raw parts (benchmarks.controller_step --standard-only)."""
    d = _load("controller_step")
    return _table(d, ["pedestrians", "candidates l", "sensing radius [m]", "members",
                      "sensed (mean)", "step p50 / p99 [ms]", "dynamics batch p50 [ms]",
                      "barrier batch p50 [ms]", "step / parts"],
                  [[str(r["pedestrians"]), str(r["candidates"]), f"{r['sensing_radius_m']:.0f}",
                    str(r["members"]), f"{r['sensed_mean']:.1f}", _pair(r, "step"),
                    f"{r['dynamics_batch_p50_ms']:.2f}", f"{r['barrier_batch_p50_ms']:.2f}",
                    f"{r['ratio_step_to_parts']:.2f}"] for r in d["rows"]])


def smpc_ratios() -> str:
    """S-MPC's decision over the paper's depth x branching grid, as a multiple of one
    barrier's l = 128 SN-CBF step at the same N in the same run (controller_step)."""
    d = _load("controller_step")
    return _table(d, ["pedestrians", "depth d", "branching b", "S-MPC p50 / p99 [ms]",
                      "x SN-CBF (l = 128, p50)"],
                  [[str(r["pedestrians"]), str(r["depth"]), str(r["branching"]),
                    _pair(r, "step"), f"{r['ratio_to_sncbf_l128']:.1f}"]
                   for r in d["smpc_rows"]])


TABLES = {"sim_step": sim_step, "controller_standard": controller_standard,
          "smpc_ratios": smpc_ratios, "controller_twin_rule": controller_twin_rule,
          "controller_density": controller_density,
          "controller_density_caps": controller_density_caps, "highway_step": highway_step,
          "render_fps": render_fps, "dynamics_predict": dynamics_predict,
          "sweep_scaling": sweep_scaling, "ppo_throughput": ppo_throughput}
"""Derived-table name -> function, merged into experiments.report_tables.DERIVED."""

