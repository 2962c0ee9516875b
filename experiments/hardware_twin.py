"""The hardware experiment as a MuJoCo twin: train among 2 pedestrians, deploy among 6.

    python -m experiments.hardware_twin [--seed 0] [--train] [--full] [--walls]

An indoor room (8 m x 8 m by default) with the 1/10-scale car. The SN-CBF is an
ensemble (mean B) of 3 barriers trained among 2 pedestrians with seeds 0, 1, 2
(checkpoints/sncbf_car_p2.pt, sncbf_car_p2_s1.pt, sncbf_car_p2_s2.pt, from `python -m
experiments.train_sncbf --robot car --pedestrians 2 --seed S`, the defaults; --members 1
deploys the seed-0 barrier alone); deployment puts 6 in the same room, 3x the density,
as in the paper's hardware test. On the same randomised episodes: SN-CBF (the barrier
filter over the deployed planner, controllers.compositions.DEPLOYED; --composition and
--overrides change it), planner_alone (the same planner with the barrier replaced by
"every candidate is safe": what the barrier contributes), sncbf_paper (the paper's
controller: the filter over the goal-distance ranking, a control failure when nothing is
feasible), the goal-seeking nominal controller, S-PFM (SN-CBF and S-PFM share the
learned dynamics), and the privileged planner's floor row (true-world look-ahead: how
many failures any controller could have avoided; not a method). The table ends with
the exact McNemar tests of SN-CBF against planner alone, the paper's controller and
S-PFM.

Default: the shipped checkpoints, 5 seeds x 6 episodes per controller (117 s measured on
2 cores, videos included).
--train: first re-fits the car dynamics and re-trains the SN-CBF members from scratch
         (into the run folder; all members at once, --train-workers to limit), then
         evaluates with those (`--train --full --seed 10 --no-floor`: 1,128 s measured);
         --train-seed S trains another draw (seeds S, S + 1, ...) on the same episodes.
--full:  the paper's evaluation scale: 5 seeds x 50 episodes per controller.
--seed 10: evaluation seeds 10-14, never used for a choice (the headline figures).
--barrier / --dynamics: deploy other checkpoints (e.g. from experiments.train_sncbf);
         --barrier A.pt,B.pt,C.pt deploys the ensemble of several barriers.
Outputs, all or none: results/hardware_twin/ (episodes.csv, summary.json with provenance,
table.txt), videos/hardware_twin.mp4 (one SN-CBF episode filmed over the whole room, with
the aggregated barrier's level sets: red zero, orange 0.5, blue 0.95; the car's path;
time, controller and B), and videos/hardware_twin_side_by_side.mp4 (SN-CBF beside S-PFM
on the same episode).
"""
from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from multiprocessing import get_context
from pathlib import Path

import numpy as np
import torch
from tqdm import tqdm

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.controllers.compositions import PAPER, ROW_LEGEND, planner_alone
from sncbf_mj.common.paths import REPO_DIR, RESULTS_DIR, VIDEOS_DIR
from sncbf_mj.common.provenance import provenance
from sncbf_mj.evaluation.episodes import run_episode
from sncbf_mj.evaluation.empty_sets import analyse_empty_sets
from sncbf_mj.evaluation.failures import analyse_failures
from sncbf_mj.evaluation.runner import episode_seed, evaluate, summarise_rows
from sncbf_mj.evaluation.specs import ControllerSpec, EvalProtocol, ScenarioSpec
from sncbf_mj.evaluation.report import FLOOR_LABEL, table
from sncbf_mj.evaluation.stats import paired_failures
from sncbf_mj.render.level_sets import level_set_overlay
from sncbf_mj.render.video import EpisodeVideo, side_by_side
from sncbf_mj.training.barrier_data import DataConfig
from sncbf_mj.training.pipeline import BarrierTrainingConfig


TWIN_SENSING_RADIUS = 3.0
"""[m] the twin's barriers' sensing radius (the shipped ones were trained with it; the
fitted rule of scenarios.sensing gives the car 2.9 m)."""

@dataclass(frozen=True)
class Args:
    seed: int = 0
    """First evaluation seed; seeds are seed .. seed + seeds - 1."""
    seeds: int = 5
    episodes: int = 6
    """Episodes per seed and controller."""
    pedestrians: int = 6
    """Deployment crowd (training used 2)."""
    train_pedestrians: int = 2
    room_half_size: float = 4.0
    """[m] half the side of the room."""
    time_limit: float = 20.0
    composition: str = "deployed"
    """The SN-CBF row's composition (controllers.compositions.COMPOSITIONS: deployed, the
    filter over the deployed planner; paper, the paper's controller)."""
    overrides: str = ""
    """JSON changes to that composition, e.g. '{"filter": {"tier": "paper"}, "planner":
    {"repulsion": {"horizon": 2.0}}}' (the fields of controllers.sncbf.SNCBFConfig)."""
    ablations: bool = True
    """Also run, on the same episodes, planner_alone (the same planner, no barrier) and
    sncbf_paper (the paper's controller: the filter over the goal-distance ranking)."""
    pedestrians_see_robot: bool = False
    """Whether the ORCA pedestrians avoid the car."""
    walls: bool = False
    """Walls around the room: a wall contact is a collision; controllers see each wall as a
    static obstacle (the barrier was trained without walls; docs/twin.md)."""
    members: int = 3
    """SN-CBF ensemble size: barriers trained with seeds 0 .. members - 1 (with --train:
    train_seed .. train_seed + members - 1); 1: a single barrier, as in the paper."""
    train_seed: int | None = None
    """With --train: the seed of the dynamics fit and of the first member (default: --seed).
    Another value is another training draw evaluated on the same episodes."""
    barrier: str = ""
    """SN-CBF checkpoint(s) to deploy instead of the shipped members; comma-separated
    checkpoints deploy their ensemble (mean B, sncbf_mj/models/ensemble.py)."""
    dynamics: str = ""
    """Car dynamics checkpoint instead of checkpoints/dynamics_car.pt."""
    workers: int = 2
    train_workers: int = 0
    """With --train: members trained at once, each in its own one-thread process (0: all
    of them; on 2 cores three at once finish sooner than two and then one). The members'
    results do not depend on it (docs/twin.md)."""
    train: bool = False
    full: bool = False
    analyse_failures: bool = False
    """For every failed SN-CBF and S-PFM episode, find the last step from which the
    privileged planner could still escape: 'let in' or 'trapped from the start'
    (sncbf_mj/evaluation/failures.py); and for every SN-CBF control failure, whether each
    sensed pedestrian alone admitted an action (a composition failure) or one admitted
    none (sncbf_mj/evaluation/empty_sets.py)."""
    floor: bool = True
    """Add the privileged planner's floor row: how many failures any controller could
    have avoided (it simulates the true world ahead; not a deployable method)."""
    video: bool = True
    video_name: str = "hardware_twin.mp4"
    out: str = ""
    """Run folder; default results/hardware_twin."""
    progress: bool = True

    def __post_init__(self):
        for name in ("seeds", "episodes", "pedestrians", "train_pedestrians", "members", "workers"):
            check_int(f"--{name.replace('_', '-')}", getattr(self, name), low=1)
        check_int("--train-workers", self.train_workers, low=0, fix="0 (every member at once) "
                  "or a positive count")
        check_int("--seed", self.seed, low=0)
        if self.train_seed is not None:
            check_int("--train-seed", self.train_seed, low=0)
            if not self.train:
                raise ValueError("--train-seed sets the seed of --train's fits: add --train, "
                                 "or drop --train-seed")
        self.sncbf_config()  # an unknown composition or a bad override is a usage error
        check_real("--room-half-size", self.room_half_size, low=1.0)
        check_real("--time-limit", self.time_limit, low=0.0, low_open=True)

    @property
    def first_train_seed(self) -> int:
        """The dynamics fit's seed and the first member's (the evaluation seed unless set)."""
        return self.seed if self.train_seed is None else self.train_seed

    def sncbf_config(self):
        """The SN-CBF row's SNCBFConfig: the composition with the overrides applied."""
        from sncbf_mj.controllers.compositions import composed
        return composed(self.composition, self.overrides)


def _train_member(args) -> str:
    """Worker: one SN-CBF training run (train_sncbf.Args; its own process, one thread)."""
    from experiments import train_sncbf
    torch.set_num_threads(1)
    train_sncbf.main(args)
    return args.out


def train_checkpoints(a: Args, run: Path) -> tuple[Path, str]:
    """Fit the dynamics, then train the members, `a.train_workers` at a time (0: all at
    once). Returns the dynamics path and the comma-separated member paths."""
    from experiments import fit_dynamics, train_sncbf
    dyn = run / "checkpoints" / "dynamics_car.pt"
    fit_dynamics.main(fit_dynamics.Args(robot="car", seed=a.first_train_seed, out=str(dyn),
                                        results=str(run / "dynamics"),
                                        progress=a.progress))
    at_once = min(a.train_workers or a.members, a.members)
    parallel = at_once > 1
    jobs = [train_sncbf.Args(
                config=BarrierTrainingConfig(data=DataConfig(robot="car", pedestrians=a.train_pedestrians,
                                                             sensing_radius=TWIN_SENSING_RADIUS),
                                             seed=seed, test_pedestrians=a.pedestrians),
                out=str(run / "checkpoints" / f"sncbf_car_p{a.train_pedestrians}_s{seed}.pt"),
                dynamics=str(dyn), run_dir=str(run / "sncbf" / f"s{seed}"),
                progress=a.progress and not parallel)
            for seed in range(a.first_train_seed, a.first_train_seed + a.members)]
    if not parallel:
        return dyn, ",".join(_train_member(j) for j in jobs)
    bar = tqdm(total=len(jobs), desc="SN-CBF members", disable=not a.progress)
    outs = []
    with ProcessPoolExecutor(at_once, mp_context=get_context("spawn")) as pool:
        for out in pool.map(_train_member, jobs):
            outs.append(out)
            bar.update()
    bar.close()
    return dyn, ",".join(outs)


def shipped_barrier(a: Args) -> str:
    """The shipped members' checkpoints, comma-separated (seeds 0 .. members - 1)."""
    from experiments.train_sncbf import default_checkpoint
    return ",".join(str(default_checkpoint("car", a.train_pedestrians, seed))
                    for seed in range(a.members))




FLOOR_WITH_WALLS = {"horizon": 30}
"""The floor's plans with --walls: 3 s ahead instead of 1.5 s. Beside a wall, boxed in by a
pedestrian, the 1.5 s plans only creep (seeds 0-4 x 10: 5 of 50 timeouts; 3 s: 2 of 50;
docs/twin.md)."""


def controller_specs(a: Args, dynamics: str, barrier: str) -> list[ControllerSpec]:
    """The twin's controllers: SN-CBF, (--ablations) planner alone and the paper's
    controller, the nominal goal-seeker, S-PFM and (--floor) the privileged planner."""
    config = a.sncbf_config()
    shared = {"dynamics": dynamics, "barrier": barrier}
    specs = [ControllerSpec("sncbf", {**shared, "config": config})]
    if a.ablations:
        specs += [ControllerSpec("sncbf", {**shared, "config": planner_alone(config)},
                                 label="planner_alone"),
                  ControllerSpec("sncbf", {**shared, "config": PAPER}, label="sncbf_paper")]
    specs += [ControllerSpec("nominal"),
              ControllerSpec("spfm", {"dynamics": dynamics, "candidates": config.candidates})]
    if a.floor:
        specs.append(ControllerSpec("privileged_planner", FLOOR_WITH_WALLS if a.walls else {},
                                    label=FLOOR_LABEL))
    return specs


def render_episode(scenario: ScenarioSpec, spec: ControllerSpec, seed: int, path: Path,
                   label: str, write: bool = True) -> tuple[dict, list]:
    """One episode of one controller filmed from above the whole room: its path, the
    goal, the aggregated barrier's level sets (SN-CBF), and time, controller and B."""
    env = scenario.make(spec.history_len(scenario.robot))
    ctrl = spec.build(env, seed)
    video = EpisodeVideo(env.model, path, fps=1.0 / env.config.control_dt, view="room")
    levels = spec.name == "sncbf"

    def film(obs, b=None):
        text = [f"t = {env.time:4.1f} s", f"controller: {label}"]
        if b is not None and np.isfinite(b):
            text.append(f"aggregated B = {b:.2f}")
        video.capture(env.data, obs.ego[:2], obs.goal,
                      (level_set_overlay(ctrl, obs),) if levels else (), text)

    film(env.reset(seed=seed))
    result = run_episode(env, ctrl, seed, on_step=lambda e, obs, info, d: film(obs, d.barrier))
    video.close(write)
    return result.row(), video.frames


def render_deployment(scenario: ScenarioSpec, controllers: list[ControllerSpec], a: Args,
                      sncbf_path: Path, pair_path: Path) -> dict:
    """SN-CBF on episode 0 of the first seed, and S-PFM beside it on the same episode."""
    s = episode_seed(a.seed, 0)
    by_name = {c.row_name: c for c in controllers}
    row, left = render_episode(scenario, by_name["sncbf"], s, sncbf_path, "SN-CBF")
    other, right = render_episode(scenario, by_name["spfm"], s, pair_path, "S-PFM", write=False)
    side_by_side(pair_path, left, right, fps=10.0)
    return {"sncbf": row, "spfm": other}


def main(a: Args) -> dict:
    t0 = time.perf_counter()
    run = Path(a.out) if a.out else RESULTS_DIR / "hardware_twin"
    episodes = 50 if a.full else a.episodes
    if a.train and (a.barrier or a.dynamics):
        raise ValueError("--train makes its own checkpoints: drop --barrier/--dynamics, or --train")
    video_path = Path(a.video_name) if Path(a.video_name).is_absolute() else VIDEOS_DIR / a.video_name
    pair_path = video_path.with_name(video_path.stem + "_side_by_side.mp4")
    extra = {video_path: "--video-name", pair_path: "--video-name"} if a.video else {}
    with StagedRun(run, "--out", extra) as stage:  # all of the run's files, or none
        if a.train:
            dyn, bar = train_checkpoints(a, stage.dir)
            # the members live in the staged folder now and in the run folder afterwards
            final = lambda p: str(run / Path(p).relative_to(stage.dir))
            dyn_shown, bar_shown = final(dyn), ",".join(final(p) for p in bar.split(","))
        else:
            dyn = Path(a.dynamics) if a.dynamics else REPO_DIR / "checkpoints" / "dynamics_car.pt"
            bar = a.barrier or shipped_barrier(a)
            dyn_shown, bar_shown = str(dyn), str(bar)
        scenario = ScenarioSpec(robot="car", pedestrians=a.pedestrians,
                                arena_half_size=a.room_half_size, time_limit=a.time_limit,
                                pedestrians_see_robot=a.pedestrians_see_robot, walls=a.walls)
        protocol = EvalProtocol(seeds=tuple(range(a.seed, a.seed + a.seeds)),
                                episodes_per_seed=episodes, workers=a.workers)
        controllers = controller_specs(a, str(dyn), str(bar))
        for c in controllers:  # fail fast, in this process, on a missing or mismatched checkpoint
            c.build(scenario.make(c.history_len(scenario.robot)), 0)
        rows = evaluate(scenario, controllers, protocol, progress=a.progress)
        summary = summarise_rows(rows)
        names = {c.row_name for c in controllers}
        paired = [paired_failures(rows, "sncbf", rival)
                  for rival in ("planner_alone", "sncbf_paper", "spfm") if rival in names]
        analysis = None
        if a.analyse_failures:
            analysis = {c.row_name: analyse_failures(scenario, c, rows)
                        for c in controllers if c.name in ("sncbf", "spfm")}
            for c in controllers:
                if c.name == "sncbf":
                    analysis[c.row_name]["empty_sets"] = analyse_empty_sets(scenario, c, rows)
        write_csv_atomic(stage.dir / "episodes.csv", rows)
        video = None
        if a.video:
            filmed = render_deployment(scenario, controllers, a, stage.path_for(video_path),
                                         stage.path_for(pair_path))
            video = {"path": str(video_path), "side_by_side": str(pair_path),
                     "episode": filmed["sncbf"], "spfm_episode": filmed["spfm"]}
        text = table(summary, paired, ROW_LEGEND)
        result = {"experiment": "hardware_twin", "summary": summary, "paired": paired,
                  "failure_analysis": analysis,
                  "video": video,
                  "scenario": dataclasses.asdict(scenario), "protocol": dataclasses.asdict(protocol),
                  "controllers": [dataclasses.asdict(c) for c in controllers],
                  "args": dataclasses.asdict(a), "git": git_hash(),
                  "wall_s": time.perf_counter() - t0,
                  "checkpoints": {"dynamics": dyn_shown, "barrier": bar_shown}}
        result["provenance"] = provenance("experiments.hardware_twin", a, result,
                                          staged=(stage.dir, run) if a.train else None)
        write_json_atomic(stage.dir / "summary.json", result)
        write_atomic(stage.dir / "table.txt", (text + "\n").encode())
    print(f"\nHardware twin: trained among {a.train_pedestrians}, deployed among "
          f"{a.pedestrians} pedestrians, {len(protocol.seeds)} seeds x {episodes} episodes\n{text}")
    for name, an in (analysis or {}).items():
        print(f"{name}: {an['failures']} failures, {an['let_in']} let in (an escape existed "
              f"earlier; {an['let_in_within_0_5_s']} within the last 0.5 s), "
              f"{an['trapped_from_start']} trapped from the start")
        if "empty_sets" in an:
            e = an["empty_sets"]
            print(f"{name}: {e['control_failures']} control failures, {e['composition']} of "
                  f"them composition failures (each sensed obstacle alone admits an action, "
                  f"none all), {e['single']} where one obstacle alone admits none")
    if video:
        print(f"video: {video['path']} (SN-CBF: {video['episode']['outcome']}); "
              f"{video['side_by_side']} (SN-CBF beside S-PFM: {video['spfm_episode']['outcome']})")
    print(f"wrote {run}/summary.json, episodes.csv, table.txt in {result['wall_s']:.0f} s")
    return result


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    torch.set_num_threads(1)
    run_command(main, parse_args())