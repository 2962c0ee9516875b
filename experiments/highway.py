"""The paper's highway table: collision rate (%) of SN-CBF and DQN at 6, 12, 24 and 36
vehicles, mean (std) over evaluation seeds.

    python -m experiments.highway                 # shipped checkpoints, small grid (~10 min)
    python -m experiments.highway --full          # 50 episodes per seed
    python -m experiments.highway --train         # retrain SN-CBF and every DQN first

Rows: sncbf (trained among 6 vehicles), dqn_6 (DQN trained among 6), dqn_matched (a DQN
trained at each count), idle (IDLE every decision: the traffic's own avoidance, a
reference). Writes results/highway/<name>/{episodes.csv, summary.json, table.md} and
videos/highway_sncbf_v36.mp4 (one SN-CBF episode at 36 vehicles), all or nothing.
Headline figures use evaluation seeds 10-14 (the default); choices were made on 0-9.
"""
from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
from functools import lru_cache

os.environ.setdefault("MUJOCO_GL", "egl")

from sncbf_mj.common.io import StagedRun, git_hash, write_csv_atomic, write_json_atomic  # noqa: E402
from sncbf_mj.common.paths import RESULTS_DIR, VIDEOS_DIR  # noqa: E402
from sncbf_mj.common.provenance import provenance  # noqa: E402
from sncbf_mj.evaluation.highway_episodes import highway_episode, paired, table  # noqa: E402
from sncbf_mj.scenarios.highway import VEHICLE_COUNTS, HighwayConfig, HighwayEnv  # noqa: E402
from experiments.train_highway_dqn import dqn_path  # noqa: E402
from experiments.train_highway_sncbf import SNCBF_PATH  # noqa: E402
from sncbf_mj.common.cli import parse_dataclass, run_command  # noqa: E402
from sncbf_mj.common.validation import check_int  # noqa: E402
from sncbf_mj.controllers.highway_sncbf import FRAMES, check_frame  # noqa: E402

CONTROLLERS = ("sncbf", "dqn_6", "dqn_matched", "idle")
PAPER = {"NCBF": {6: (1.93, 0.24), 12: (7.43, 0.38), 24: (13.5, 0.33), 36: (15.4, 0.70)},
         "DQN": {6: (12.0, 0.67), 12: (20.7, 0.89), 24: (27.7, 1.56), 36: (28.6, 2.89)}}


SNCBF_DRAWS = 6
"""SN-CBF training draws deployed together by default (chosen on evaluation seeds 0-9:
docs/highway.md)."""
SNCBF_ENSEMBLE = tuple(str(SNCBF_PATH.with_name(f"{SNCBF_PATH.stem}{'' if s == 0 else f'_s{s}'}.pt"))
                       for s in range(SNCBF_DRAWS))
"""The shipped SN-CBF training draws (seeds 0-5), deployed together by default."""
SNCBF_DEFAULT = (SNCBF_ENSEMBLE, 0.0, FRAMES[0])
"""The SN-CBF row's (checkpoint paths, margin, frame) by default."""


def _train_sncbf(args) -> str:
    """Worker: one SN-CBF training draw (seed, checkpoint path), one thread."""
    import torch
    torch.set_num_threads(1)
    from experiments import train_highway_sncbf
    seed, path = args
    train_highway_sncbf.main(train_highway_sncbf.Args(seed=seed, out=path))
    return path


@lru_cache(maxsize=None)
def _sncbf_models(paths: tuple[str, ...]):
    """The first checkpoint's dynamics and every checkpoint's barrier, loaded once per
    worker process."""
    import torch
    torch.set_num_threads(1)
    from sncbf_mj.models.highway_checkpoint import load_highway
    loaded = [load_highway(p) for p in paths]
    return loaded[0][0], [b for _, b, _ in loaded]


@lru_cache(maxsize=None)
def _dqn_model(vehicles: int):
    import torch
    torch.set_num_threads(1)
    from stable_baselines3 import DQN
    path = dqn_path(vehicles)
    if not path.is_file():
        raise FileNotFoundError(f"no DQN checkpoint at {path}; train it with "
                                f"`python -m experiments.train_highway_dqn --vehicles {vehicles}`")
    return DQN.load(path, device="cpu")


def controller(name: str, env: HighwayEnv, sncbf: tuple = SNCBF_DEFAULT):
    """The table's row `name` as a meta-action controller for `env`; sncbf: (checkpoint
    paths, margin, frame) of the SN-CBF row."""
    from sncbf_mj.controllers.highway_baselines import ConstantMetaAction, DQNMetaActions
    from sncbf_mj.controllers.highway_sncbf import HighwaySNCBFController
    if name == "sncbf":
        paths, margin, frame = sncbf
        dynamics, barriers = _sncbf_models(tuple(paths))
        return HighwaySNCBFController(dynamics, barriers, env.lanes_y, margin=margin, frame=frame)
    if name in ("dqn_6", "dqn_matched"):
        model = _dqn_model(6 if name == "dqn_6" else env.config.vehicles)
        return DQNMetaActions(model, env.road_half_width)
    if name == "idle":
        return ConstantMetaAction()
    raise ValueError(f"unknown controller {name!r}; choose from {CONTROLLERS}")


def job(args) -> list[dict]:
    """(controller, vehicles, seed, episodes, sncbf) -> rows; sncbf: (paths, margin, frame)."""
    name, vehicles, seed, episodes, sncbf = args
    env = HighwayEnv(HighwayConfig(vehicles=vehicles))
    ctrl = controller(name, env, sncbf)
    return [dict(controller=name, **highway_episode(env, ctrl, seed, e)) for e in range(episodes)]


def record_video(path, vehicles: int, seed: int, episode: int,
                 sncbf: tuple = SNCBF_DEFAULT) -> None:
    from sncbf_mj.render.video import EpisodeVideo
    env = HighwayEnv(HighwayConfig(vehicles=vehicles))
    video = EpisodeVideo(env.model, path, width=640, height=360, fps=5.0, distance=70.0,
                         elevation=-55.0, azimuth=90.0)
    ctrl = controller("sncbf", env, sncbf)
    periods = {"k": 0}

    def hook(e):
        periods["k"] += 1
        if periods["k"] % 2 == 0:
            s = e.robot.read_state(e.data)
            video.capture(e.data, s[:2], s[:2], text=[f"SN-CBF, {vehicles} vehicles, t = {e.data.time:4.1f} s",
                                                      f"speed {s[3]:4.1f} m/s"])
    env.period_hook = hook
    highway_episode(env, ctrl, seed, episode)
    video.close()


def write_learning_curves(path, counts, sncbf_path: str | None = None) -> None:
    """The shipped DQNs' and SN-CBF's learning curves (from their checkpoints) in one figure."""
    from sncbf_mj.render.plots import plot_highway_learning
    from sncbf_mj.training.highway_dqn import read_dqn_metadata
    from sncbf_mj.models.highway_checkpoint import load_highway
    curves = {n: read_dqn_metadata(dqn_path(n))["curve"] for n in counts if dqn_path(n).is_file()}
    history = None
    if sncbf_path and os.path.isfile(sncbf_path):
        history = load_highway(sncbf_path)[2]["report"]["curve"]
    plot_highway_learning(path, curves, history)


def format_table(summary: dict, counts, tests: dict | None = None) -> str:
    """The paper's table in markdown, then the collision counts, the exact McNemar tests of
    SN-CBF against each DQN, the mean speeds and the traffic near the ego."""
    head = "| method | " + " | ".join(str(n) for n in counts) + " |"
    lines = [head, "|---" * (len(counts) + 1) + "|"]
    for name, cells in summary.items():
        lines.append(f"| {ROW_LABELS.get(name, name)} | " + " | ".join(
            f"{cells[n]['mean']:.1f} ({cells[n]['std']:.1f})" if n in cells else "-" for n in counts) + " |")
    for name, cells in PAPER.items():
        lines.append(f"| paper {name} | " + " | ".join(
            f"{cells[n][0]} ({cells[n][1]})" if n in cells else "-" for n in counts) + " |")
    per_cell = {c["episodes"] for cells in summary.values() for c in cells.values()}
    lines += ["", f"Collision % per cell, mean (std) over seeds. Collisions of "
              f"{'/'.join(map(str, sorted(per_cell)))} episodes per cell, at "
              + " / ".join(map(str, counts)) + " vehicles:"]
    for name, cells in summary.items():
        lines.append(f"- {ROW_LABELS.get(name, name)}: " + " / ".join(
            str(cells[n]["collisions"]) if n in cells else "-" for n in counts)
            + "; mean speed " + " / ".join(
            f"{cells[n]['mean_speed']:.1f}" if n in cells else "-" for n in counts) + " m/s")
    for key, per_count in (tests or {}).items():
        rival = key.removeprefix("sncbf_vs_")
        lines.append(f"- exact McNemar, SN-CBF against {ROW_LABELS.get(rival, rival)}: p = " + " / ".join(
            f"{per_count[n]['exact_mcnemar_p']:.2g}" if n in per_count else "-" for n in counts))
    if "sncbf" in summary and summary["sncbf"]:
        cells = summary["sncbf"]
        lines.append("- SN-CBF's barrier set: forward invariance " + " / ".join(
            f"{cells[n]['forward_invariance']:.3f}" if n in cells else "-" for n in counts)
            + ", empty feasible sets per 100 decisions " + " / ".join(
            f"{cells[n]['empty_per_100']:.1f}" if n in cells else "-" for n in counts))
    near = next((s for s in summary.values() if s), None)
    if near:
        lines.append("- vehicles within +-50 m of the ego (first row): " + " / ".join(
            f"{near[n]['vehicles_within_50m']:.1f}" if n in near else "-" for n in counts))
    return "\n".join(lines)


ROW_LABELS = {"sncbf": "SN-CBF (trained among 6)", "dqn_6": "DQN trained among 6",
              "dqn_matched": "DQN trained at each count", "idle": "IDLE every decision (reference)"}


@dataclass(frozen=True)
class Args:
    counts: tuple[int, ...] = VEHICLE_COUNTS
    """Traffic vehicle counts, one column each."""
    controllers: tuple[str, ...] = CONTROLLERS
    """Rows: any of sncbf, dqn_6, dqn_matched, idle."""
    seed: int = 10
    """First evaluation seed (10-14: the headline seeds; choices are made on 0-9)."""
    seeds: int = 5
    episodes: int = 6
    """Episodes per seed (--full: 50)."""
    full: bool = False
    """The headline scale: 50 episodes per seed."""
    train: bool = False
    """Retrain SN-CBF and the DQNs first."""
    workers: int = 2
    video: bool = True
    """Record one SN-CBF episode at 36 vehicles."""
    sncbf: tuple[str, ...] = SNCBF_ENSEMBLE
    """SN-CBF checkpoint(s) to deploy; several: an ensemble (the barriers' minimum, the
    first one's dynamics)."""
    margin: float = 0.0
    """SN-CBF's deployed margin: feasible iff every B_j(x') > margin."""
    frame: str = FRAMES[0]
    """The barrier's reference frame for a meta-action: "candidate" (its own predicted
    pose) or "current" (the ego's pose now)."""
    name: str = ""
    """results/highway/<name> (default: default, or full with --full)."""

    def __post_init__(self):
        check_int("--seeds", self.seeds, low=1)
        check_int("--episodes", self.episodes, low=1)
        check_int("--workers", self.workers, low=1)
        unknown = sorted(set(self.controllers) - set(CONTROLLERS))
        if unknown:
            raise ValueError(f"--controllers: {unknown} are not rows; choose from {CONTROLLERS}")
        check_frame("--frame", self.frame)
        for n in self.counts:
            check_int("--counts", n, low=0)
            HighwayConfig(vehicles=n)  # refuses a count that does not fit the road


def main(argv=None):
    a = parse_dataclass(Args, argv, __doc__)
    episodes = 50 if a.full else a.episodes
    sncbf = (tuple(a.sncbf), a.margin, a.frame)
    name = a.name or ("full" if a.full else "default")
    counts, controllers = list(a.counts), list(a.controllers)
    if a.train:
        from experiments import train_highway_dqn
        with ProcessPoolExecutor(a.workers) as pool:  # the draws, `--workers` at a time
            list(pool.map(_train_sncbf, list(enumerate(SNCBF_ENSEMBLE))))
        for n in sorted({6, *counts}):
            train_highway_dqn.main(["--vehicles", str(n)])
    jobs = [(c, n, s, episodes, sncbf) for c in controllers for n in counts
            for s in range(a.seed, a.seed + a.seeds)]
    print(f"{len(jobs)} jobs, {len(jobs) * episodes} episodes")
    t0 = time.perf_counter()
    rows: list[dict] = []
    with ProcessPoolExecutor(a.workers) as pool:
        for i, out in enumerate(pool.map(job, jobs)):
            rows += out
            print(f"\r{i + 1}/{len(jobs)} jobs, {time.perf_counter() - t0:.0f} s", end="", flush=True)
    print()
    summary = table(rows, controllers, counts)
    tests = {f"sncbf_vs_{d}": paired(rows, "sncbf", d, counts)
             for d in ("dqn_6", "dqn_matched") if "sncbf" in controllers and d in controllers}
    text = format_table(summary, counts, tests)
    video = VIDEOS_DIR / "highway_sncbf_v36.mp4"
    extra = {} if not a.video or "sncbf" not in controllers else {video: "--no-video"}
    with StagedRun(RESULTS_DIR / "highway" / name, "--name", extra) as stage:
        write_csv_atomic(stage.dir / "episodes.csv", rows)
        result = {
            "table": summary, "paired": tests, "paper": PAPER, "git": git_hash(),
            "seeds": list(range(a.seed, a.seed + a.seeds)), "episodes_per_seed": episodes,
            "sncbf_margin": a.margin, "sncbf_frame": a.frame,
            "checkpoints": {"sncbf": list(a.sncbf), **{f"dqn_{n}": str(dqn_path(n)) for n in sorted({6, *counts})}},
            "seconds": time.perf_counter() - t0}
        result["provenance"] = provenance("experiments.highway", a, result)
        write_json_atomic(stage.dir / "summary.json", result)
        (stage.dir / "table.md").write_text(text + "\n")
        write_learning_curves(stage.dir / "learning.png", sorted({6, *counts}), a.sncbf[0])
        if extra:
            record_video(stage.path_for(video), 36, a.seed, 0, sncbf)
    print("collision rate % (mean (std) over seeds", f"{a.seed}-{a.seed + a.seeds - 1},", f"{episodes} episodes each)")
    print(text)
    for k, v in tests.items():
        print(k, {n: (t["failures"], round(t["exact_mcnemar_p"], 4)) for n, t in v.items()})


if __name__ == "__main__":
    run_command(main)