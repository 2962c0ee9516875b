"""Calibrate the density study's scene, with the privileged floor as the instrument.

    python -m experiments.calibrate_density --robots car --densities 6 600 \\
        --half-sizes 13.5 20 --radii 0.3 0.2 --top-speeds 1.5 1.0 --crowds blind reactive

A candidate scene is the "crossing" arena (scenarios.arenas) with one half size, one
pedestrian radius, one top preferred speed (speeds uniform in [SPEED_LOW, top]), one route
scale (the route box, shortest route and time limit scaled) and a blind or a reactive
crowd (pedestrians that see the robot; `--seen-scales`: how much room a reactive crowd
gives it). For each candidate and robot it runs, on the same
episodes:
- the nominal goal-seeker at the lowest density: the 1x scene must not be trivial, the
  nominal fails at least NOMINAL_MIN there;
- the floor (privileged planner, true-world look-ahead, not a method) at every density,
  densest first: the scene must be feasible, the floor fails at most FLOOR_MAX at each.
A candidate qualifies when both hold for every robot. `--floor JSON` makes the instrument
stronger (PlannerConfig fields: a longer horizon, lead-in plans), at a higher cost. With --stop-early (default) a
candidate's remaining cells are skipped once one of its cells has failed a criterion
(the order is fixed, so the run is still reproducible); skipped cells show as "-".

Calibration is a choice, so it runs on the choice seeds (default --seed 0). Jobs are kept
in the resumable store results/calibrate_density/jobs/ (evaluation.sweep), so a stopped
calibration, run again, carries on. The run folder results/calibrate_density/<name>/
(episodes.csv, summary.json with provenance, table.txt) appears in one piece at the end.
"""
from __future__ import annotations

import dataclasses
import itertools
import json
import time
from dataclasses import dataclass
from pathlib import Path

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.common.paths import RESULTS_DIR
from sncbf_mj.common.provenance import provenance
from sncbf_mj.common.settings import with_overrides
from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.controllers.privileged_planner import PlannerConfig
from sncbf_mj.evaluation.executors import get_executor
from sncbf_mj.evaluation.report import FLOOR_LABEL
from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
from sncbf_mj.evaluation.sweep import JobStore, SweepJob, run_sweep
from sncbf_mj.robots import NAVIGATION_ROBOTS, PAPER_ROBOTS
from sncbf_mj.scenarios.arenas import DENSITIES, get_arena

ARENA = "crossing"
FLOOR_MAX = 0.05
"""Largest failure rate of the floor at any density for a feasible scene."""
NOMINAL_MIN = 0.15
"""Smallest failure rate of the nominal goal-seeker at the lowest density (1x)."""
SPEED_LOW = 0.5
"""[m/s] lowest preferred pedestrian speed (human walking: 0.5-1.5 m/s)."""
HUMAN_RADII = (0.2, 0.3)
"""[m] pedestrian radii allowed (human values)."""
CROWDS = ("blind", "reactive")


@dataclass(frozen=True)
class Scene:
    """One candidate scene."""
    half_size: float
    radius: float
    top_speed: float
    crowd: str
    route_scale: float = 1.0
    """The crossing arena's route box (half side 5 m), smallest route (6 m) and time
    limit (25 s) times this: longer routes meet more of the crowd."""
    seen_scale: float = 1.0
    """A reactive crowd avoids the robot as a disc of this many times its radius
    (ScenarioSpec.seen_radius_scale): below 1 it yields less than the robot needs."""

    def spec(self, robot: str, pedestrians: int) -> ScenarioSpec:
        base = get_arena(ARENA)
        route = {} if self.route_scale == 1.0 else dict(
            route_half_size=base.route_half_size * self.route_scale,
            min_goal_distance=base.min_goal_distance * self.route_scale,
            time_limit=base.time_limit * self.route_scale)
        return ScenarioSpec(robot=robot, pedestrians=pedestrians, arena=ARENA,
                            arena_half_size=self.half_size, pedestrian_radius=self.radius,
                            pedestrian_speed_range=(SPEED_LOW, self.top_speed),
                            pedestrians_see_robot=self.crowd == "reactive",
                            seen_radius_scale=None if self.seen_scale == 1.0 else self.seen_scale,
                            **route)

    def name(self) -> str:
        route = "" if self.route_scale == 1.0 else f", routes x{self.route_scale:g}"
        seen = "" if self.seen_scale == 1.0 else f" (robot seen at x{self.seen_scale:g} radius)"
        return (f"half {self.half_size:g} m, r {self.radius:g} m, v <= {self.top_speed:g} m/s, "
                f"{self.crowd}{seen}{route}")


@dataclass(frozen=True)
class Args:
    robots: tuple[str, ...] = PAPER_ROBOTS
    """Robots (sncbf_mj.robots.ROBOTS); a scene qualifies only if it does for every one."""
    densities: tuple[int, ...] = DENSITIES
    """Pedestrian counts; the nominal runs at the lowest, the floor at each."""
    half_sizes: tuple[float, ...] = (13.5,)
    """[m] arena half sizes to try (the crossing arena's is 13.5)."""
    radii: tuple[float, ...] = (0.3,)
    """[m] pedestrian radii to try, within HUMAN_RADII."""
    top_speeds: tuple[float, ...] = (1.5,)
    """[m/s] top preferred pedestrian speeds to try, within [SPEED_LOW, 1.5]."""
    crowds: tuple[str, ...] = CROWDS
    """"blind" (pedestrians ignore the robot) and/or "reactive" (they see it)."""
    route_scales: tuple[float, ...] = (1.0,)
    """Route box, smallest route and time limit as multiples of the crossing arena's
    (Scene.route_scale); the route box must fit the arena."""
    seen_scales: tuple[float, ...] = (1.0,)
    """Reactive crowds only: the robot's radius as pedestrians avoid it, as multiples of
    its own (Scene.seen_scale; how much room they give it)."""
    floor: str = ""
    """JSON changes to the floor's PlannerConfig (controllers.privileged_planner), e.g.
    '{"horizon": 20, "lead_in": 5}' (a stronger instrument, at a higher cost); empty: the
    density study's floor row."""
    seed: int = 0
    """First seed; seeds are seed .. seed + seeds - 1 (choice seeds: 0-9)."""
    seeds: int = 2
    episodes: int = 10
    """Episodes per seed and cell (the issue asks for at least 20 per cell in all)."""
    stop_early: bool = True
    """Skip a candidate's remaining cells once one cell has failed its criterion."""
    executor: str = "local"
    """"local" (process pool) or "ray"."""
    address: str = ""
    workers: int = 2
    name: str = "default"
    """Run folder name under results/calibrate_density/."""
    root: str = ""
    """Folder of run folders and of the job store (default: results/calibrate_density)."""
    progress: bool = True

    def __post_init__(self):
        for name in ("seeds", "episodes", "workers"):
            check_int(f"--{name}", getattr(self, name), low=1)
        check_int("--seed", self.seed, low=0)
        bad = [r for r in self.robots if r not in NAVIGATION_ROBOTS]
        if bad:
            raise ValueError(f"--robots: {bad} are not robots; choose from {sorted(NAVIGATION_ROBOTS)}")
        if not self.densities:
            raise ValueError("--densities: give at least one pedestrian count")
        for name in ("robots", "densities", "half_sizes", "radii", "top_speeds", "crowds",
                     "route_scales", "seen_scales"):
            values = getattr(self, name)
            if len(set(values)) != len(values):
                raise ValueError(f"--{name.replace('_', '-')} {list(values)}: a value is given "
                                 "twice; give each once")
        for n in self.densities:
            check_int("--densities", n, low=1)
        for h in self.half_sizes:
            check_real("--half-sizes", h, low=1.0, fix="an arena half size in metres")
        for r in self.radii:
            check_real("--radii", r, low=HUMAN_RADII[0], high=HUMAN_RADII[1],
                       fix=f"pedestrian radii stay within human values {HUMAN_RADII} m")
        for v in self.top_speeds:
            check_real("--top-speeds", v, low=SPEED_LOW, high=1.5,
                       fix=f"top walking speeds stay within [{SPEED_LOW}, 1.5] m/s")
        for k in self.route_scales:
            check_real("--route-scales", k, low=0.2, fix="a multiple of the crossing arena's routes")
            for h in self.half_sizes:
                if get_arena(ARENA).route_half_size * k > h - 1.0:
                    raise ValueError(f"--route-scales {k:g}: a route box of half side "
                                     f"{get_arena(ARENA).route_half_size * k:g} m does not fit "
                                     f"--half-sizes {h:g} (1 m margin); lower it or enlarge the arena")
        for k in self.seen_scales:
            check_real("--seen-scales", k, low=0.0, low_open=True, high=1.0,
                       fix="a fraction (0, 1] of the robot's radius")
        if self.seen_scales != (1.0,) and "reactive" not in self.crowds:
            raise ValueError("--seen-scales shapes a reactive crowd; add --crowds reactive")
        bad = [c for c in self.crowds if c not in CROWDS]
        if bad:
            raise ValueError(f"--crowds: {bad} unknown; choose from {CROWDS}")
        get_executor(self.executor)
        floor_spec(self.floor)

    def scenes(self) -> list[Scene]:
        """Every combination; a blind crowd ignores the robot, so it gets no seen scale."""
        return [Scene(*s, seen_scale=k) for s in itertools.product(
                    self.half_sizes, self.radii, self.top_speeds, self.crowds, self.route_scales)
                for k in (self.seen_scales if s[3] == "reactive" else (1.0,))]


NOMINAL = ControllerSpec("nominal")
FLOOR = ControllerSpec("privileged_planner", label=FLOOR_LABEL)


def floor_spec(changes: str) -> ControllerSpec:
    """The floor row, with `changes` (JSON, PlannerConfig fields) applied."""
    if not changes:
        return FLOOR
    try:
        overrides = json.loads(changes)
    except json.JSONDecodeError as e:
        raise ValueError(f"--floor: not JSON ({e}); give e.g. '{{\"horizon\": 20}}'") from None
    try:
        with_overrides(PlannerConfig(), overrides, "--floor")
    except (TypeError, ValueError) as e:
        raise ValueError(f"--floor {changes}: {e}") from None
    return ControllerSpec("privileged_planner", overrides, label=FLOOR_LABEL)


def cell_jobs(a: Args, scene: Scene, robot: str, n: int, controller: ControllerSpec) -> list[SweepJob]:
    return [SweepJob(scene.spec(robot, n), controller, s, a.episodes)
            for s in range(a.seed, a.seed + a.seeds)]


def calibrate(a: Args, store: JobStore) -> tuple[list[dict], list[dict]]:
    """(episode rows, one result per scene and robot), running the cells in their fixed
    order: the nominal at the lowest density, then the floor from the densest down."""
    rows, results = [], []
    low, floor = min(a.densities), floor_spec(a.floor)
    for scene in a.scenes():
        failed = False  # some cell of this scene failed its criterion
        for robot in a.robots:
            robot_failed = False
            cells = [("nominal", low, NOMINAL)] + [("floor", n, floor)
                                                   for n in sorted(a.densities, reverse=True)]
            result = {"scene": dataclasses.asdict(scene), "scene_name": scene.name(),
                      "robot": robot, "nominal": {}, "floor": {}}
            for kind, n, spec in cells:
                if failed and a.stop_early:
                    break
                cell = run_sweep(cell_jobs(a, scene, robot, n, spec), store, a.executor,
                                 a.workers, a.address, progress=False)
                for r in cell:
                    r.update(scene=scene.name(), **{f"scene_{k}": v for k, v in
                                                    dataclasses.asdict(scene).items()})
                rows += cell
                rate = sum(not r["success"] for r in cell) / len(cell)
                result[kind][n] = {"failure_rate": rate, "episodes": len(cell),
                                   "collisions": sum(r["outcome"] == "collision" for r in cell)}
                robot_failed |= (rate > FLOOR_MAX) if kind == "floor" else (rate < NOMINAL_MIN)
                failed |= robot_failed
                if a.progress:
                    print(f"  {scene.name()}, {robot}, {kind} at {n}: failure {rate:.2f} "
                          f"of {len(cell)}", flush=True)
            result["qualifies"] = (not robot_failed and len(result["floor"]) == len(a.densities))
            results.append(result)
    return rows, results


def text_table(a: Args, results: list[dict]) -> str:
    dens = sorted(a.densities)
    head = (f"{'scene':<72}{'robot':<19}{'nominal@' + str(dens[0]):>11}"
            + "".join(f"{'floor@' + str(n):>11}" for n in dens) + "  qualifies")
    lines = [head]
    for r in results:
        cells = [r["nominal"].get(dens[0])] + [r["floor"].get(n) for n in dens]
        lines.append(f"{r['scene_name']:<72}{r['robot']:<19}"
                     + "".join(f"{c['failure_rate']:>11.2f}" if c else f"{'-':>11}" for c in cells)
                     + f"  {'yes' if r['qualifies'] else 'no'}")
    lines.append(f"\nfailure rates over {a.seeds} seeds x {a.episodes} episodes (seeds "
                 f"{a.seed}-{a.seed + a.seeds - 1}); a scene qualifies when the floor "
                 f"(privileged planner, not a method) fails <= {FLOOR_MAX} at every density "
                 f"and the nominal goal-seeker >= {NOMINAL_MIN} at {dens[0]}; '-': skipped "
                 "after an earlier cell failed")
    return "\n".join(lines)


def main(a: Args) -> dict:
    t0 = time.perf_counter()
    root = Path(a.root) if a.root else RESULTS_DIR / "calibrate_density"
    store = JobStore(root / "jobs")
    print(f"calibrate density: {len(a.scenes())} scenes x {len(a.robots)} robots, "
          f"{a.seeds} seeds x {a.episodes} episodes per cell", flush=True)
    with StagedRun(root / a.name, "--name") as stage:
        rows, results = calibrate(a, store)
        text = text_table(a, results)
        write_csv_atomic(stage.dir / "episodes.csv", rows)
        summary = {"experiment": "calibrate_density", "arena": ARENA, "results": results,
                   "qualifying": sorted({r["scene_name"] for r in results}
                                        - {r["scene_name"] for r in results if not r["qualifies"]}),
                   "criteria": {"floor_max": FLOOR_MAX, "nominal_min": NOMINAL_MIN},
                   "args": dataclasses.asdict(a), "git": git_hash(),
                   "wall_s": time.perf_counter() - t0}
        summary["provenance"] = provenance("experiments.calibrate_density", a, summary)
        write_json_atomic(stage.dir / "summary.json", summary)
        write_atomic(stage.dir / "table.txt", (text + "\n").encode())
    print(f"{text}\nwrote {root / a.name}/ in {summary['wall_s']:.0f} s")
    return summary


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())
