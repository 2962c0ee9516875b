"""Latency of one SN-CBF control step, against its raw parts, on one core.

    python -m benchmarks.controller_step [--reps 200]

For N in (6, 60, 600) pedestrians and l in (128, 512) candidates: p50 and p99 of
`SNCBFController.decide` on observations from a running episode, and, measured in the
same run, its raw parts: one learned-dynamics prediction batch (l candidates) and one
barrier evaluation batch over the pedestrians within the sensing radius (the factored
head over l x P pairs plus P history encodings). The crowd has one pedestrian per 6 m^2,
so the 3 m sensing radius holds about 5 of them at every N; a second set of rows
senses every pedestrian (radius 1000 m) to show the cost without that cut, and a third
uses the hardware twin's deployed barrier, its ensemble (3 members: about 3x the barrier cost).
Last, S-MPC over the paper's d x b grid, as a ratio to SN-CBF (one barrier, l = 128) at
the same N in the same run (goal: its best setting costs >= 10x SN-CBF).
Goal: p99 <= 20 ms at 600 pedestrians with l = 512. Last, the density study's densest
setting: each robot with a crossing-arena barrier among 600 pedestrians in that arena,
l = 512, its own sensing radius and the real sensed count, under the paper's step and under
the deployed composition (controllers.compositions.DEPLOYED), cruising and on the same
observations with the goal moved 1 m towards it, within the approach radius
(`--density-only`: just these; `--standard-only`: all but these and the twin's rows).
`--twin-rule`: the deployed composition (held-action repulsion and goal-approach plans)
against the paper's controller with the same ensemble, on the same observations of the
twin's own episodes, cruising and within the approach radius;
then both among 600 pedestrians with l = 512 (the goal above), cruising and with the goal
moved 1 m ahead of the car.
"""
from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np
import torch

import sncbf_mj  # noqa: F401
from sncbf_mj.controllers import make_controller
from benchmarks.sim_step import arena_for
from experiments.hardware_twin import Args as TwinArgs, shipped_barrier
from sncbf_mj.controllers.base import pairwise_barrier
from sncbf_mj.controllers.sampling_mpc import BRANCHINGS, DEPTHS, SMPCConfig, SamplingMPCController
from sncbf_mj.controllers.compositions import DEPLOYED, with_overrides
from sncbf_mj.controllers.planner import CostPlanner
from sncbf_mj.controllers.sncbf import SNCBFConfig, SNCBFController
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.common.io import git_hash, write_json_atomic
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR
from sncbf_mj.models.ensemble import load_barrier


def percentiles(times: list[float]) -> tuple[float, float]:
    return 1e3 * float(np.percentile(times, 50)), 1e3 * float(np.percentile(times, 99))


def decision_percentiles(ctrl, stream: list, warmup: int) -> tuple[float, float]:
    """(p50, p99) [ms] of ctrl.decide over the observations `stream`, after deciding on
    its first `warmup` ones untimed."""
    for o in stream[:warmup]:
        ctrl.decide(o)
    times = []
    with torch.no_grad():
        for o in stream:
            t = time.perf_counter()
            ctrl.decide(o)
            times.append(time.perf_counter() - t)
    return percentiles(times)


def observation_stream(n: int, reps: int, seed: int):
    """(env, reps observations) of a car driving [0.5, 0.1] among n pedestrians, one per
    6 m^2 (`benchmarks.sim_step.arena_for`)."""
    env = NavigationEnv(NavConfig(n_pedestrians=n, arena_half_size=arena_for(n), time_limit=1e9))
    env.reset(seed=seed)
    stream = []
    for _ in range(reps):
        obs, _ = env.step([0.5, 0.1])
        stream.append(obs)
    return env, stream


def bench(n: int, l: int, sense_all: bool, reps: int, seed: int, dynamics, barrier,
          members: int = 1) -> dict:
    """sense_all: every pedestrian counts (radius 1000 m), else the barrier's own radius."""
    env, obs_list = observation_stream(n, reps, seed)  # a stream of real observations
    gen = torch.Generator().manual_seed(seed)
    ctrl = SNCBFController(env.robot, dynamics, barrier, SNCBFConfig(candidates=l), gen)
    if sense_all:
        ctrl.sensing_radius = 1000.0
    radius = ctrl.sensing_radius
    for o in obs_list[:10]:
        ctrl.decide(o)
    t_step, t_dyn, t_bar, near_counts = [], [], [], []
    with torch.no_grad():
        for o in obs_list:
            t = time.perf_counter()
            ctrl.decide(o)
            t_step.append(time.perf_counter() - t)
            acts = ctrl.candidates(o.ego)
            x = torch.as_tensor(o.ego, dtype=torch.float32)
            t = time.perf_counter()
            nxt = dynamics.predict(x, acts)
            t_dyn.append(time.perf_counter() - t)
            last = o.obstacles_world[:, -1, :2]
            near = np.sum((last - o.ego[:2]) ** 2, 1) <= radius ** 2
            near_counts.append(int(near.sum()))
            h = torch.as_tensor(o.obstacles_world[near], dtype=torch.float32)
            t = time.perf_counter()
            if len(h):
                pairwise_barrier(barrier, nxt[None], h[None], x[None, :3])
            t_bar.append(time.perf_counter() - t)
    s50, s99 = percentiles(t_step)
    d50, _ = percentiles(t_dyn)
    b50, _ = percentiles(t_bar)
    return {"pedestrians": n, "candidates": l, "sensing_radius_m": radius, "members": members,
            "sensed_mean": float(np.mean(near_counts)), "step_p50_ms": s50, "step_p99_ms": s99,
            "dynamics_batch_p50_ms": d50, "barrier_batch_p50_ms": b50,
            "ratio_step_to_parts": s50 / max(d50 + b50, 1e-9)}


def bench_smpc(n: int, depth: int, branching: int, reps: int, seed: int, dynamics) -> dict:
    """p50/p99 of one S-MPC decision on the same stream of observations as `bench`."""
    env, obs_list = observation_stream(n, reps, seed)
    ctrl = SamplingMPCController(env.robot, dynamics, SMPCConfig(depth=depth, branching=branching),
                                 torch.Generator().manual_seed(seed))
    for o in obs_list[:5]:
        ctrl.decide(o)
    times = []
    for o in obs_list:
        t = time.perf_counter()
        ctrl.decide(o)
        times.append(time.perf_counter() - t)
    p50, p99 = percentiles(times)
    return {"pedestrians": n, "depth": depth, "branching": branching, "step_p50_ms": p50,
            "step_p99_ms": p99}


def bench_density_arena(robot: str, l: int, reps: int, seed: int,
                        approach_caps: tuple[int, ...] = ()) -> dict | None:
    """p50/p99 of SNCBFController.decide for `robot` among 600 pedestrians in the density
    study's arena (observations from the goal-seeker's episodes there, restarted at each
    collision), with its own crossing-arena barrier
    and the real count of pedestrians within that barrier's sensing radius. None when
    the robot has no crossing-arena barrier yet."""
    from experiments.density_study import barrier_path, controller_spec
    from sncbf_mj.scenarios.arenas import ARENAS, DENSITIES
    path = barrier_path(robot)
    if not path.is_file():
        return None
    dynamics, _ = load_dynamics(REPO_DIR / "checkpoints" / f"dynamics_{robot}.pt", robot=robot)
    barrier = load_barrier(str(path), robot=robot)
    n = max(DENSITIES)
    env = NavigationEnv(ARENAS["crossing"].nav_config(robot, n, history_len=barrier.history_len,
                                                      time_limit=1e9))
    nominal = make_controller("nominal", env, torch.Generator().manual_seed(seed))
    obs, episode = env.reset(seed=seed), 0
    nominal.reset(obs.ego)
    obs_list = []
    while len(obs_list) < reps:  # the goal-seeker's episodes, restarted when one ends
        obs, info = env.step(nominal.decide(obs).action)
        obs_list.append(obs)
        if info.collision or info.goal_reached or not info.upright:
            episode += 1
            obs = env.reset(seed=seed + episode)
            nominal.reset(obs.ego)
    study = controller_spec("sncbf", robot)  # the study's own row, with these loaded models
    study_config = dataclasses.replace(study.settings["config"], candidates=l)
    rule = lambda config: make_controller(study.name, env, torch.Generator().manual_seed(seed),
                                          **{**study.settings, "dynamics": dynamics,
                                             "barrier": barrier, "config": config})
    controllers = {
        "step": SNCBFController(env.robot, dynamics, barrier, SNCBFConfig(candidates=l),
                                torch.Generator().manual_seed(seed)),
        "study_rule": rule(study_config)}
    for cap in approach_caps:  # the study's rule with another ApproachConfig.candidates
        controllers[f"study_rule_cap{cap}"] = rule(with_overrides(
            study_config, {"planner": {"approach": {"candidates": cap}}}))
    radius = controllers["step"].sensing_radius
    sensed = [int(np.count_nonzero(np.sum((o.obstacles_world[:, -1, :2]
                                           - env.robot.position(o.ego)) ** 2, 1) <= radius ** 2))
              for o in obs_list]
    approach = [dataclasses.replace(o, goal=goal_ahead(env.robot.position(o.ego), o.goal))
                for o in obs_list]
    out = {"robot": robot, "pedestrians": n, "candidates": l}
    for name, ctrl in controllers.items():
        out[f"{name}_p50_ms"], out[f"{name}_p99_ms"] = decision_percentiles(ctrl, obs_list, 10)
        out[f"{name}_approach_p50_ms"], out[f"{name}_approach_p99_ms"] = decision_percentiles(
            ctrl, approach, 10)
    for part in ("", "approach_"):
        out[f"ratio_p50_{part or 'cruising_'}rule_to_step"] = (out[f"study_rule_{part}p50_ms"]
                                                               / out[f"step_{part}p50_ms"])
    near = [bool(np.linalg.norm(o.ego[:2] - o.goal) < DEPLOYED.planner.approach.radius) for o in obs_list]
    return {**out, "sensing_radius_m": radius, "sensed_mean": float(np.mean(sensed)),
            "within_approach_radius": int(sum(near))}


def goal_ahead(position: np.ndarray, goal: np.ndarray, distance: float = 1.0) -> np.ndarray:
    """(2,) [m] the point `distance` from `position` towards `goal`: the same observation
    with the goal moved within the approach radius (DEPLOYED.planner.approach.radius)."""
    gap = np.asarray(goal, float) - position
    return position + distance * gap / max(float(np.linalg.norm(gap)), 1e-9)


def twin_rule_rows(reps: int, seed: int) -> dict:
    """p50/p99 [ms] of SNCBFController.decide under the deployed composition and under the paper's rule
    (l = 128, the twin's 3-member ensemble), on the observations of the deployed composition episodes in
    the twin's room (6 pedestrians), split by whether the car is within the approach radius."""
    from sncbf_mj.evaluation.specs import ScenarioSpec
    twin = TwinArgs()
    dynamics, _ = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")
    barrier = load_barrier(shipped_barrier(twin), robot="car")
    scenario = ScenarioSpec(robot="car", pedestrians=twin.pedestrians,
                            arena_half_size=twin.room_half_size, time_limit=twin.time_limit)
    env = scenario.make(barrier.history_len)
    dt = env.config.control_dt
    rules = {"twin": DEPLOYED, "paper": SNCBFConfig()}
    ctrls = {k: SNCBFController(env.robot, dynamics, barrier, cfg, torch.Generator().manual_seed(seed),
                                control_dt=dt, obstacle_radius=env.obstacle_radius())
             for k, cfg in rules.items()}
    obs_list, episode = [], 0
    obs = env.reset(seed=seed)
    ctrls["twin"].reset(obs.ego)
    while len(obs_list) < reps:  # the deployed composition's own episodes, restarted when one ends
        obs_list.append(obs)
        obs, info = env.step(ctrls["twin"].decide(obs).action)
        if info.collision or info.goal_reached or info.timeout or not info.upright:
            episode += 1
            obs = env.reset(seed=seed + episode)
            ctrls["twin"].reset(obs.ego)
    near = [bool(np.linalg.norm(o.ego[:2] - o.goal) < DEPLOYED.planner.approach.radius) for o in obs_list]
    times = {k: [] for k in rules}
    with torch.no_grad():
        for o in obs_list:
            for k, c in ctrls.items():
                t = time.perf_counter()
                c.decide(o)
                times[k].append(time.perf_counter() - t)
    out = {"decisions": len(obs_list), "within_approach_radius": int(sum(near)), "episodes": episode}
    for k in rules:
        for part, mask in (("all", [True] * len(near)), ("cruising", [not m for m in near]),
                           ("approach", near)):
            sel = [t for t, m in zip(times[k], mask) if m]
            if sel:
                out[f"{k}_{part}_p50_ms"], out[f"{k}_{part}_p99_ms"] = percentiles(sel)
    out["ratio_p50_twin_to_paper"] = out["twin_all_p50_ms"] / out["paper_all_p50_ms"]
    print(f"\nThe twin's rule against the paper's (l = 128, 3 members, the twin's room, "
          f"{len(obs_list)} decisions, {sum(near)} within the approach radius):")
    for part in ("all", "cruising", "approach"):
        if f"twin_{part}_p50_ms" in out:
            print(f"{part:>9}: the deployed composition p50 {out[f'twin_{part}_p50_ms']:6.2f} p99 "
                  f"{out[f'twin_{part}_p99_ms']:6.2f} ms; paper rule p50 "
                  f"{out[f'paper_{part}_p50_ms']:6.2f} p99 {out[f'paper_{part}_p99_ms']:6.2f} ms")
    print(f"ratio of p50s, all decisions: {out['ratio_p50_twin_to_paper']:.2f}")
    return out


def twin_rule_dense_rows(reps: int, seed: int, n: int = 600, l: int = 512) -> dict:
    """p50/p99 [ms] of the deployed composition's decision with the twin's ensemble among n pedestrians
    (one per 6 m^2) and l candidates, cruising (the stream's own far goal) and on the
    same observations with the goal moved 1 m ahead of the car (within the approach
    radius), against the paper's rule on the same observations (the p99 goal)."""
    dynamics, _ = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")
    barrier = load_barrier(shipped_barrier(TwinArgs()), robot="car")
    env, cruising = observation_stream(n, reps, seed)
    ahead = lambda o: o.ego[:2] + np.array([np.cos(o.ego[2]), np.sin(o.ego[2])])
    near = [dataclasses.replace(o, goal=ahead(o)) for o in cruising]
    dt = env.config.control_dt
    out = {"pedestrians": n, "candidates": l, "members": TwinArgs().members, "decisions": reps}
    for name, cfg in (("twin", dataclasses.replace(DEPLOYED, candidates=l)),
                      ("paper", SNCBFConfig(candidates=l))):
        ctrl = SNCBFController(env.robot, dynamics, barrier, cfg, torch.Generator().manual_seed(seed),
                               control_dt=dt, obstacle_radius=env.obstacle_radius())
        for part, stream in (("cruising", cruising), ("approach", near)):
            out[f"{name}_{part}_p50_ms"], out[f"{name}_{part}_p99_ms"] = decision_percentiles(
                ctrl, stream, 5)
        if name == "twin":  # the same decisions with full-length goal-approach plans
            CostPlanner.early_stop = False
            try:
                out["twin_approach_full_plans_p50_ms"], out["twin_approach_full_plans_p99_ms"] = (
                    decision_percentiles(ctrl, near, 5))
            finally:
                CostPlanner.early_stop = True
    print(f"\nThe twin's rule among {n} pedestrians, l = {l}, {out['members']} members "
          f"(goal p99 <= 20 ms):")
    for part in ("cruising", "approach"):
        print(f"{part:>9}: the deployed composition p50 {out[f'twin_{part}_p50_ms']:6.2f} p99 "
              f"{out[f'twin_{part}_p99_ms']:6.2f} ms; paper rule p50 "
              f"{out[f'paper_{part}_p50_ms']:6.2f} p99 {out[f'paper_{part}_p99_ms']:6.2f} ms")
    print(f" approach with full-length plans (no early end): p50 "
          f"{out['twin_approach_full_plans_p50_ms']:6.2f} p99 {out['twin_approach_full_plans_p99_ms']:6.2f} ms")
    for part in ("cruising", "approach"):
        out[f"ratio_p50_{part}_twin_to_paper"] = out[f"twin_{part}_p50_ms"] / out[f"paper_{part}_p50_ms"]
    out["ratio_p50_approach_early_to_full"] = (out["twin_approach_p50_ms"]
                                               / out["twin_approach_full_plans_p50_ms"])
    print("ratios of p50s: deployed / paper cruising {:.2f}, approach {:.2f}; early end / full "
          "plans {:.2f}".format(out["ratio_p50_cruising_twin_to_paper"],
                                out["ratio_p50_approach_twin_to_paper"],
                                out["ratio_p50_approach_early_to_full"]))
    return out


def density_rows(reps: int, seed: int, approach_caps: tuple[int, ...] = ()) -> list[dict]:
    from sncbf_mj.robots import PAPER_ROBOTS
    rows = [r for robot in PAPER_ROBOTS
            if (r := bench_density_arena(robot, 512, reps, seed, approach_caps))]
    print(f"\nSN-CBF at the density study's densest setting (600 pedestrians, crossing arena, "
          f"l = 512; goal p99 <= 20 ms): the paper's step, and the study's rule (the deployed composition):")
    print(f"{'robot':>18} {'radius':>7} {'sensed':>7} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'rule p50':>9} {'rule p99':>9} {'goal 1 m: p50':>14} {'p99':>7} {'rule p50':>9} "
          f"{'rule p99':>9}")
    for r in rows:
        print(f"{r['robot']:>18} {r['sensing_radius_m']:7.1f} {r['sensed_mean']:7.1f} "
              f"{r['step_p50_ms']:7.2f} {r['step_p99_ms']:7.2f} {r['study_rule_p50_ms']:9.2f} "
              f"{r['study_rule_p99_ms']:9.2f} {r['step_approach_p50_ms']:14.2f} "
              f"{r['step_approach_p99_ms']:7.2f} {r['study_rule_approach_p50_ms']:9.2f} "
              f"{r['study_rule_approach_p99_ms']:9.2f}")
    for cap in approach_caps:
        print(f"approach plans for at most {cap} candidates (ApproachConfig.candidates), goal 1 m "
              "ahead, p50 / p99 ms: " + ", ".join(
                  f"{r['robot']} {r[f'study_rule_cap{cap}_approach_p50_ms']:.1f} / "
                  f"{r[f'study_rule_cap{cap}_approach_p99_ms']:.1f}" for r in rows))
    return rows


def main(argv=None) -> dict:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--reps", type=int, default=200)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default=str(RESULTS_DIR / "controller_step.json"))
    p.add_argument("--density-only", action="store_true",
                   help="only the density study's rows (600 pedestrians, crossing arena)")
    p.add_argument("--approach-caps", type=int, nargs="*", default=[],
                   help="with --density-only: also time the study's rule with at most this many "
                        "candidates getting goal-approach plans (ApproachConfig.candidates)")
    p.add_argument("--twin-rule", action="store_true",
                   help="only the twin's rule against the paper's, on the twin's episodes")
    p.add_argument("--standard-only", action="store_true",
                   help="only the standard rows (N x l, sensing cut, the twin's ensemble) and "
                        "S-MPC's ratios to them; --density-only and --twin-rule time the rest")
    args = p.parse_args(argv)
    if args.approach_caps and not args.density_only:
        p.error("--approach-caps times the density study's rows; add --density-only")
    if sum((args.density_only, args.twin_rule, args.standard_only)) > 1:
        p.error("--density-only, --twin-rule and --standard-only each time one part: pick one")
    torch.set_num_threads(1)
    if args.twin_rule:
        rows = twin_rule_rows(args.reps, args.seed)
        rows["dense"] = twin_rule_dense_rows(args.reps, args.seed)
        out = str(RESULTS_DIR / "controller_step_twin_rule.json") if args.out == p.get_default("out") else args.out
        write_json_atomic(out, {"benchmark": "controller_step", "threads": 1, "git": git_hash(),
                                "twin_rule": rows})
        print(f"wrote {out}")
        return {"twin_rule": rows}
    if args.density_only:
        rows = density_rows(args.reps, args.seed, tuple(args.approach_caps))
        out = str(RESULTS_DIR / "controller_step_density.json") if args.out == p.get_default("out") else args.out
        write_json_atomic(out, {"benchmark": "controller_step", "threads": 1, "git": git_hash(),
                                "density_rows": rows, "goal": "p99 <= 20 ms at 600, l = 512",
                                "deployed_approach_candidates": DEPLOYED.planner.approach.candidates})
        print(f"wrote {out}")
        return {"density_rows": rows}
    dynamics, _ = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")
    twin = TwinArgs()  # the hardware twin's deployed barrier, and its seed-0 member alone
    single = load_barrier(shipped_barrier(dataclasses.replace(twin, members=1)), robot="car")
    ensemble = load_barrier(shipped_barrier(twin), robot="car")
    rows = [bench(n, l, every, args.reps, args.seed, dynamics, single)
            for every in (False, True) for n in (6, 60, 600) for l in (128, 512)]
    rows += [bench(n, l, False, args.reps, args.seed, dynamics, ensemble, members=twin.members)
             for n in (6, 60, 600) for l in (128, 512)]
    print(f"{'N':>4} {'l':>4} {'radius':>7} {'B x':>4} {'sensed':>7} {'p50 ms':>7} {'p99 ms':>7} "
          f"{'dyn ms':>7} {'B ms':>7} {'ratio':>6}")
    for r in rows:
        print(f"{r['pedestrians']:4d} {r['candidates']:4d} {r['sensing_radius_m']:7.0f} {r['members']:4d} "
              f"{r['sensed_mean']:7.1f} {r['step_p50_ms']:7.2f} {r['step_p99_ms']:7.2f} "
              f"{r['dynamics_batch_p50_ms']:7.2f} {r['barrier_batch_p50_ms']:7.2f} "
              f"{r['ratio_step_to_parts']:6.2f}")
    base = {r["pedestrians"]: r["step_p50_ms"] for r in rows
            if r["candidates"] == 128 and r["members"] == 1 and r["sensing_radius_m"] < 100}
    smpc = [bench_smpc(n, d, b, max(20, args.reps // 10), args.seed, dynamics)
            for n in (6, 600) for d in DEPTHS for b in BRANCHINGS]
    print(f"\nS-MPC against SN-CBF (one barrier, l = 128) at the same N, same run:")
    print(f"{'N':>4} {'d':>2} {'b':>3} {'p50 ms':>8} {'p99 ms':>8} {'x SN-CBF':>9}")
    for r in smpc:
        r["ratio_to_sncbf_l128"] = r["step_p50_ms"] / base[r["pedestrians"]]
        print(f"{r['pedestrians']:4d} {r['depth']:2d} {r['branching']:3d} {r['step_p50_ms']:8.2f} "
              f"{r['step_p99_ms']:8.2f} {r['ratio_to_sncbf_l128']:9.1f}")
    result = {"benchmark": "controller_step", "threads": 1, "git": git_hash(), "rows": rows,
              "smpc_rows": smpc, "goal": "p99 <= 20 ms at 600 pedestrians, l = 512"}
    if args.standard_only:
        write_json_atomic(args.out, result)
        print(f"wrote {args.out}")
        return result
    dens = density_rows(args.reps, args.seed)
    twin_rule = twin_rule_rows(args.reps, args.seed)
    twin_rule["dense"] = twin_rule_dense_rows(args.reps, args.seed)
    result.update(density_rows=dens, twin_rule=twin_rule)
    write_json_atomic(args.out, result)
    print(f"wrote {args.out}")
    return result


if __name__ == "__main__":
    main()
