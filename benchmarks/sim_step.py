"""Control-step cost of the crowd world, against its raw parts, in one process.

    python -m benchmarks.sim_step [--steps 200] [--out results/sim_step.json]

For N in (6, 60, 600) pedestrians it times, on the same scene and poses:
  full   NavigationEnv.step (ORCA + mocap updates + n_substeps mj_step + contact scan
         + observation), while the goal-seeking car drives from goal to goal;
  orca   pyrvo's do_step alone;
  mj     mj_step x n_substeps alone, with every pedestrian's collision bits off;
  io     pyrvo's per-agent binding calls alone (set each preferred velocity, read each
         new velocity): no batch call exists, so this cost is part of any use of pyrvo;
and reports the full step's ratio to orca + mj (the target), and to orca + mj + io. The raw parts are replayed from
snapshots of the full run, so all three see the same poses. Goal: ratio <= 1.5 at 600.
"""
from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
import pyrvo

import sncbf_mj  # noqa: F401
from sncbf_mj.controllers.nominal import GoalSeekingController
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import RESULTS_DIR


def arena_for(n: int) -> float:
    """[m] half size that keeps the crowd at one pedestrian per ~6 m^2 (min 5 m)."""
    return max(5.0, 0.5 * np.sqrt(6.0 * n))


def time_per_call(fn, steps: int) -> float:
    t = time.perf_counter()
    for _ in range(steps):
        fn()
    return (time.perf_counter() - t) / steps


def bench(n: int, steps: int, seed: int) -> dict:
    env = NavigationEnv(NavConfig(n_pedestrians=n, arena_half_size=arena_for(n),
                                  time_limit=1e9, min_goal_distance=4.0))
    rng = np.random.default_rng(seed)
    obs = env.reset(rng=rng)
    ctrl = GoalSeekingController(env.robot)
    t_full = 0.0
    snapshots = []
    for i in range(steps + 10):  # the car drives to goal after goal; env.step alone is timed
        action = ctrl(obs.ego, obs.goal)
        if i >= 10:
            snapshots.append((env.get_world_state(), action))
        t = time.perf_counter()
        obs, info = env.step(action)
        if i >= 10:  # warm-up steps are not timed
            t_full += time.perf_counter() - t
        if info.goal_reached:
            env.set_goal(env.draw_goal(rng, margin=1.0))
    t_full /= steps

    # Raw parts, replayed from the same snapshots so that they see the same poses.
    m, d, idx = env.model, env.data, env.physics.index
    sim, k = env.crowd._sim, env.physics.n_substeps
    t_orca = t_mj = t_io = 0.0
    for world, action in snapshots:
        env.set_world_state(world)
        pref = env.crowd.preferred_velocity().tolist()
        t = time.perf_counter()
        list(map(sim.set_agent_pref_velocity, range(n), pref))
        t_io += time.perf_counter() - t
        t = time.perf_counter()
        sim.do_step()
        t_orca += time.perf_counter() - t
        t = time.perf_counter()
        list(map(pyrvo.Vector2.to_tuple, map(sim.get_agent_velocity, range(n))))
        t_io += time.perf_counter() - t
        env.physics.set_state(world.physics)
        env.robot.apply_action(d, env.robot.check_action(action))
        m.geom_contype[idx.pedestrian_geoms] = 0
        m.body_contype[idx.pedestrian_bodies] = 0
        t = time.perf_counter()
        for _ in range(k):
            mujoco.mj_step(m, d)
        t_mj += time.perf_counter() - t
        env.physics.uncull()
    t_orca /= steps
    t_mj /= steps
    t_io /= steps
    raw = t_orca + t_mj
    return {"pedestrians": n, "arena_half_size_m": arena_for(n), "substeps": k,
            "full_step_ms": 1e3 * t_full, "orca_do_step_ms": 1e3 * t_orca,
            "mj_step_x_substeps_ms": 1e3 * t_mj, "orca_binding_io_ms": 1e3 * t_io,
            "ratio_full_to_raw": t_full / raw, "ratio_full_to_raw_plus_io": t_full / (raw + t_io),
            "control_steps_per_s": 1.0 / t_full,
            "real_time_factor": env.config.control_dt / t_full}


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(RESULTS_DIR / "sim_step.json"))
    args = p.parse_args(argv)
    rows = [bench(n, args.steps, args.seed) for n in (6, 60, 600)]
    print(f"{'N':>5} {'full ms':>8} {'orca ms':>8} {'mj ms':>8} {'io ms':>7} {'ratio':>6} "
          f"{'+io':>5} {'steps/s':>8} {'RTF':>6}")
    for r in rows:
        print(f"{r['pedestrians']:5d} {r['full_step_ms']:8.3f} {r['orca_do_step_ms']:8.3f} "
              f"{r['mj_step_x_substeps_ms']:8.3f} {r['orca_binding_io_ms']:7.3f} "
              f"{r['ratio_full_to_raw']:6.2f} {r['ratio_full_to_raw_plus_io']:5.2f} "
              f"{r['control_steps_per_s']:8.1f} {r['real_time_factor']:6.1f}")
    result = {"benchmark": "sim_step", "git": git_hash(), "seed": args.seed,
              "steps": args.steps, "rows": rows, "goal": "ratio <= 1.5 at 600 pedestrians"}
    write_json_atomic(args.out, result)
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
