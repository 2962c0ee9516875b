"""Soak test: hours of simulated time per robot among 60 pedestrians under random
bang-bang control, looking for NaNs, MuJoCo warnings, flips and slow-down.

    python -m benchmarks.soak [--hours 1.0] [--pedestrians 60] [--seed 0]

Contacts do not end episodes here (RL training will not stop at them either). An
episode restarts when the robot flips, leaves the arena or after 60 s. Bang-bang: each
action component is at its lower or upper bound, held for 1-10 control periods.
Per robot it reports non-finite states, MuJoCo warning counts by kind, flips (episodes
that ended tipped over), contacts, and the drift of the per-step time (mean of the last
10% of steps over the first 10%; 1.0 = no slow-down). Writes results/soak.json.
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


def soak(robot: str, hours: float, pedestrians: int, seed: int) -> dict:
    half = arena_for(pedestrians)
    env = NavigationEnv(NavConfig(robot=robot, n_pedestrians=pedestrians, arena_half_size=half,
                                  time_limit=EPISODE_S))
    rng = np.random.default_rng(seed)
    lo, hi = env.robot.action_low, env.robot.action_high
    steps = int(round(hours * 3600 / env.config.control_dt))
    times = np.empty(steps)
    counts = {"episodes": 1, "non_finite": 0, "flips": 0, "left_arena": 0, "contact_steps": 0}
    warnings = np.zeros(len(env.data.warning), dtype=np.int64)
    env.reset(rng=rng)
    action, hold = lo.copy(), 0
    for t in range(steps):
        if hold == 0:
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
        if restart:
            warnings += [w.number for w in env.data.warning]
            env.reset(rng=rng)
            counts["episodes"] += 1
    warnings += [w.number for w in env.data.warning]
    tenth = max(1, steps // 10)
    return {"robot": robot, "pedestrians": pedestrians, "arena_half_size_m": half,
            "simulated_s": steps * env.config.control_dt, "steps": steps, **counts,
            "mujoco_warnings": {mujoco.mjtWarning(i).name: int(n) for i, n in enumerate(warnings) if n},
            "step_ms_mean": 1e3 * float(times.mean()),
            "drift_last_over_first": float(times[-tenth:].mean() / times[:tenth].mean()),
            "real_time_factor": float(steps * env.config.control_dt / times.sum())}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--hours", type=float, default=1.0, help="simulated hours per robot")
    p.add_argument("--pedestrians", type=int, default=60)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--robots", nargs="+", default=sorted(NAVIGATION_ROBOTS), choices=sorted(NAVIGATION_ROBOTS))
    p.add_argument("--out", default=str(RESULTS_DIR / "soak.json"))
    a = p.parse_args(argv)
    if not (a.hours > 0 and np.isfinite(a.hours)):
        p.error(f"--hours must be a finite number > 0, got {a.hours}")
    rows = []
    for r in a.robots:
        rows.append(soak(r, a.hours, a.pedestrians, a.seed))
        x = rows[-1]
        print(f"{r:18s} {x['simulated_s']:7.0f} s simulated, {x['episodes']:4d} episodes, "
              f"non-finite {x['non_finite']}, flips {x['flips']}, left arena {x['left_arena']}, "
              f"contact steps {x['contact_steps']}, warnings {x['mujoco_warnings'] or 'none'}, "
              f"{x['step_ms_mean']:.2f} ms/step, drift {x['drift_last_over_first']:.2f}", flush=True)
    result = {"benchmark": "soak", "git": git_hash(), "hours_per_robot": a.hours, "rows": rows}
    write_json_atomic(a.out, result)
    print(f"wrote {a.out}")
    return result


if __name__ == "__main__":
    main()
