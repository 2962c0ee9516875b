"""Soak test: hours of simulated time per robot among pedestrians, under random
bang-bang control or a deployed controller, looking for NaNs, MuJoCo warnings, flips
and slow-down.

    python -m benchmarks.soak [--hours 1.0] [--pedestrians 60] [--seed 0]
    python -m benchmarks.soak --controller sncbf --pedestrians 600 --hours 0.1

Contacts do not end episodes here (RL training will not stop at them either). An
episode restarts when the robot flips, leaves the arena or after 60 s. Bang-bang: each
action component is at its lower or upper bound, held for 1-10 control periods.
`--controller ROW`: a density-study row (experiments.density_study.controller_spec,
e.g. sncbf, the deployed SN-CBF) decides every period and gets a new goal each time it
reaches one. Per robot it reports non-finite states, MuJoCo warning counts by kind,
flips (episodes that ended tipped over), contacts, infeasible decisions, and the drift
of the per-step time (mean of the last 10% of steps over the first 10%; 1.0 = no
slow-down), for the simulation step and the decision apart. Writes results/soak.json.
"""
from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

import sncbf_mj  # noqa: F401
from benchmarks.sim_step import arena_for
from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import RESULTS_DIR
from sncbf_mj.robots import NAVIGATION_ROBOTS
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

EPISODE_S = 60.0


def drift(times: np.ndarray) -> float:
    """Mean of the last 10% of `times` over the first 10%."""
    tenth = max(1, len(times) // 10)
    return float(times[-tenth:].mean() / times[:tenth].mean())


def soak(robot: str, hours: float, pedestrians: int, seed: int, controller: str = "") -> dict:
    half = arena_for(pedestrians)
    spec = None
    if controller:
        from experiments.density_study import controller_spec
        spec = controller_spec(controller, robot)
    history = spec.history_len(robot) if spec is not None else NavConfig.history_len
    env = NavigationEnv(NavConfig(robot=robot, n_pedestrians=pedestrians, arena_half_size=half,
                                  time_limit=EPISODE_S, history_len=history))
    rng = np.random.default_rng(seed)
    lo, hi = env.robot.action_low, env.robot.action_high
    steps = int(round(hours * 3600 / env.config.control_dt))
    times, decide_times = np.empty(steps), np.zeros(steps)
    counts = {"episodes": 1, "non_finite": 0, "flips": 0, "left_arena": 0, "contact_steps": 0,
              "goals": 0, "infeasible_decisions": 0}
    warnings = np.zeros(len(env.data.warning), dtype=np.int64)
    obs = env.reset(rng=rng)
    policy = spec.build(env, seed) if spec is not None else None
    if policy is not None:
        policy.reset(obs.ego)
    action, hold = lo.copy(), 0
    for t in range(steps):
        if policy is not None:
            t0 = time.perf_counter()
            decision = policy.decide(obs)
            decide_times[t] = time.perf_counter() - t0
            action = decision.action
            counts["infeasible_decisions"] += not decision.feasible
        elif hold == 0:
            action = np.where(rng.random(len(lo)) < 0.5, lo, hi)
            hold = int(rng.integers(1, 11))
        hold -= 1
        t0 = time.perf_counter()
        try:
            obs, info = env.step(action)
            restart = False
        except FloatingPointError:
            counts["non_finite"] += 1
            restart = True
        times[t] = time.perf_counter() - t0
        if not restart:
            counts["contact_steps"] += info.collision
            if not info.upright:
                counts["flips"] += 1
                restart = True
            elif np.max(np.abs(obs.ego[:2])) > half:
                counts["left_arena"] += 1
                restart = True
            restart |= info.timeout
            if not restart and info.goal_reached:
                counts["goals"] += 1
                env.set_goal(env.draw_goal(rng, margin=1.0))
                obs = env.observation()
        if restart:
            warnings += [w.number for w in env.data.warning]
            obs = env.reset(rng=rng)
            if policy is not None:
                policy.reset(obs.ego)
            counts["episodes"] += 1
    warnings += [w.number for w in env.data.warning]
    out = {"robot": robot, "pedestrians": pedestrians, "arena_half_size_m": half,
           "controller": controller or "bang-bang",
           "simulated_s": steps * env.config.control_dt, "steps": steps, **counts,
           "mujoco_warnings": {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(warnings) if n},
           "step_ms_mean": 1e3 * float(times.mean()),
           "drift_last_over_first": drift(times),
           "real_time_factor": float(steps * env.config.control_dt / times.sum())}
    if policy is not None:
        out.update({"decide_ms_mean": 1e3 * float(decide_times.mean()),
                    "decide_ms_p99": 1e3 * float(np.percentile(decide_times, 99)),
                    "decide_drift_last_over_first": drift(decide_times)})
    return out


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--hours", type=float, default=1.0, help="simulated hours per robot")
    p.add_argument("--pedestrians", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robots", nargs="+", default=sorted(NAVIGATION_ROBOTS), choices=sorted(NAVIGATION_ROBOTS))
    p.add_argument("--controller", default="", help="a density-study row that decides "
                   "(e.g. sncbf); default: random bang-bang actions")
    p.add_argument("--out", default=str(RESULTS_DIR / "soak.json"))
    a = p.parse_args(argv)
    if not (a.hours > 0 and np.isfinite(a.hours)):
        p.error(f"--hours must be a finite number > 0, got {a.hours}")
    rows = []
    for r in a.robots:
        rows.append(soak(r, a.hours, a.pedestrians, a.seed, a.controller))
        x = rows[-1]
        print(f"{r:18s} {x['simulated_s']:7.0f} s simulated, {x['episodes']:4d} episodes, "
              f"non-finite {x['non_finite']}, flips {x['flips']}, left arena {x['left_arena']}, "
              f"contact steps {x['contact_steps']}, warnings {x['mujoco_warnings'] or 'none'}, "
              f"{x['step_ms_mean']:.2f} ms/step, drift {x['drift_last_over_first']:.2f}"
              + (f", goals {x['goals']}, infeasible {x['infeasible_decisions']}, decide "
                 f"{x['decide_ms_mean']:.1f} ms (p99 {x['decide_ms_p99']:.1f}), decide drift "
                 f"{x['decide_drift_last_over_first']:.2f}" if a.controller else ""), flush=True)
    result = {"benchmark": "soak", "git": git_hash(), "hours_per_robot": a.hours,
              "controller": a.controller or "bang-bang", "rows": rows}
    write_json_atomic(a.out, result)
    print(f"wrote {a.out}")
    return result


if __name__ == "__main__":
    main()
