"""The narrow corridor (paper Sec. VII, "Alleviating Narrow Corridors in APF").

    python -m experiments.narrow_corridor [--variants 24] [--seed 0]

A scripted scene: two files of pedestrians walk slowly along the robot's route and
leave a narrow moving gap between them; the robot starts behind them and its goal lies
beyond, so it must pass through the gap (or around), where a potential field's
repulsions from both sides conflict. Variant v (seed + v) draws the gap's free width
(0.9-1.4 m), the files' speed (0.2-0.5 m/s), their length (3-4 pedestrians) and a
lateral offset of the robot's start (+-0.3 m). Rows: G-PFM on the Dubins robot (it
uses analytic dynamics), S-PFM, and SN-CBF on the Dubins robot and on the car (the
density study's barriers, trained among 6 pedestrians in the crossing arena), all on
the same variants; pedestrians are blind to the robot. Writes
results/narrow_corridor/ (outcomes.csv, summary.json, corridor.png: three panels with
paths and, for SN-CBF, the aggregated barrier's level sets when the robot is at the
gap) in one piece, and prints each row's outcomes and the width of the band between
the 0 and 1 level sets for the two robots (the paper: the bicycle model's is wider).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import numpy as np
import torch

import sncbf_mj  # noqa: F401
from experiments.density_study import controller_spec
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.common.paths import RESULTS_DIR
from sncbf_mj.common.provenance import provenance
from sncbf_mj.common.validation import check_int
from sncbf_mj.evaluation.episodes import classify
from sncbf_mj.evaluation.specs import ControllerSpec
from sncbf_mj.models.landscape import landscape
from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

ROWS = (("gpfm", "dubins"), ("spfm", "dubins"), ("sncbf", "dubins"), ("sncbf", "car"))


@dataclass(frozen=True)
class Variant:
    gap: float
    """[m] free width between the two files."""
    speed: float
    """[m/s] the files' walking speed along +x."""
    length: int
    """pedestrians per file."""
    offset: float
    """[m] lateral offset of the robot's start."""

    @staticmethod
    def draw(seed: int) -> "Variant":
        rng = np.random.default_rng(seed)
        return Variant(float(rng.uniform(0.9, 1.4)), float(rng.uniform(0.2, 0.5)),
                       int(rng.integers(3, 5)), float(rng.uniform(-0.3, 0.3)))


def corridor_env(robot: str, v: Variant, history_len: int) -> tuple[NavigationEnv, object]:
    """The scene for one variant and robot; returns (env, first observation)."""
    r = CrowdConfig.radius
    n = 2 * v.length
    env = NavigationEnv(NavConfig(robot=robot, n_pedestrians=n, arena_half_size=8.0,
                                  time_limit=20.0, history_len=history_len,
                                  crowd=CrowdConfig(speed_range=(v.speed, v.speed))))
    xs = 0.0 + 0.7 * np.arange(v.length)
    y = v.gap / 2 + r
    peds = np.concatenate([np.column_stack([xs, np.full(v.length, y)]),
                           np.column_stack([xs, np.full(v.length, -y)])])
    obs = env.reset_to(np.array([-3.0, v.offset]), 0.0, np.array([6.0, 0.0]), peds,
                       np.random.default_rng(0))
    env.crowd.goal = peds + np.array([7.0, 0.0])  # walk straight along +x
    env.crowd.pref_speed[:] = v.speed
    return env, obs


def run_variant(name: str, robot: str, v: Variant, seed: int, keep_path: bool = False) -> dict:
    spec = controller_spec(name, robot)
    k = spec.history_len(robot)
    env, obs = corridor_env(robot, v, k)
    ctrl = spec.build(env, seed)
    ctrl.reset(obs.ego)
    path, snapshot = [obs.ego[:2].copy()], None
    while True:
        d = ctrl.decide(obs)
        obs, info = env.step(d.action)
        path.append(obs.ego[:2].copy())
        if snapshot is None and obs.ego[0] >= np.min(obs.obstacles_world[:, -1, 0]) - 0.8:
            snapshot = (obs.ego.copy(), obs.obstacles_world.copy())  # at the gap's mouth
        outcome = classify(info, d)
        if outcome is not None:
            break
    row = {"controller": spec.row_name, "robot": robot, "seed": seed, **dataclasses.asdict(v),
           "outcome": outcome, "time": info.time}
    if keep_path:
        row["path"] = np.array(path)
        row["snapshot"] = snapshot
        row["peds"] = obs.obstacles_world
    return row


def band_width(spec: ControllerSpec, robot: str, snapshot) -> float:
    """[m^2] area where 0 < B_agg < 1 around the snapshot: the band between the level sets."""
    barrier = spec._models(robot)["barrier"]
    xs, ys, val = landscape(barrier, snapshot[0], snapshot[1], half=3.0, n=61)
    cell = (xs[1] - xs[0]) * (ys[1] - ys[0])
    return float(np.count_nonzero((val > 1e-6) & (val < 1 - 1e-6)) * cell)


@dataclass(frozen=True)
class Args:
    variants: int = 24
    seed: int = 0
    """Variant v uses seed + v for the scene and the controller."""
    progress: bool = True

    def __post_init__(self):
        check_int("--variants", self.variants, low=1)
        check_int("--seed", self.seed, low=0)


def main(a: Args) -> dict:
    t0 = time.perf_counter()
    torch.set_num_threads(1)
    run = RESULTS_DIR / "narrow_corridor"
    variants = [Variant.draw(a.seed + i) for i in range(a.variants)]
    rows, shown = [], {}
    for name, robot in ROWS:
        for i, v in enumerate(variants):
            r = run_variant(name, robot, v, a.seed + i, keep_path=(i == 0))
            if i == 0:
                shown[(name, robot)] = (r.pop("path"), r.pop("snapshot"), r.pop("peds"))
            rows.append(r)
        if a.progress:
            print(f"{name} on {robot}: done ({time.perf_counter() - t0:.0f} s)")
    summary = {}
    for name, robot in ROWS:
        label = controller_spec(name, robot).row_name
        sub = [r for r in rows if r["controller"] == label and r["robot"] == robot]
        summary[f"{label} / {robot}"] = {o: sum(r["outcome"] == o for r in sub)
                                         for o in sorted({r["outcome"] for r in rows})}
    bands = {robot: band_width(controller_spec("sncbf", robot), robot, shown[("sncbf", robot)][1])
             for robot in ("dubins", "car") if shown[("sncbf", robot)][1] is not None}
    with StagedRun(run, "results/narrow_corridor") as stage:
        write_csv_atomic(stage.dir / "outcomes.csv", rows)
        result = {
            "experiment": "narrow_corridor", "outcomes": summary, "band_area_m2": bands,
            "variants": [dataclasses.asdict(v) for v in variants], "args": dataclasses.asdict(a),
            "git": git_hash(), "wall_s": time.perf_counter() - t0}
        result["provenance"] = provenance("experiments.narrow_corridor", a, result)
        write_json_atomic(stage.dir / "summary.json", result)
        write_atomic(stage.dir / "table.md", (outcome_table(summary, bands, len(variants)) + "\n").encode())
        plot_corridor(stage.dir / "corridor.png", shown)
    for k, v in summary.items():
        print(f"{k:<28} " + ", ".join(f"{o} {c}" for o, c in v.items()))
    print("band between the 0 and 1 level sets at the gap [m^2]: "
          + ", ".join(f"{k} {v:.2f}" for k, v in bands.items()))
    print(f"wrote {run}/ in {time.perf_counter() - t0:.0f} s")
    return {"outcomes": summary, "bands": bands}


def outcome_table(summary: dict, bands: dict, variants: int) -> str:
    """The rows' outcomes over the same variants, and the level-set bands, in markdown."""
    outcomes = sorted({o for v in summary.values() for o in v})
    lines = [f"Outcomes over the same {variants} variants:", "",
             "| row | " + " | ".join(outcomes) + " |", "|---" * (len(outcomes) + 1) + "|"]
    lines += [f"| {k} | " + " | ".join(str(v.get(o, 0)) for o in outcomes) + " |"
              for k, v in summary.items()]
    lines += ["", "Level-set band (0 < B_agg < 1) around the robot at the gap's mouth, variant 0: "
              + ", ".join(f"{k} {v:.2f} m^2" for k, v in bands.items()) + "."]
    return "\n".join(lines)


def plot_corridor(path, shown: dict) -> None:
    from sncbf_mj.render.plots import _plt, _save
    plt = _plt()
    panels = [("gpfm", "dubins"), ("sncbf", "dubins"), ("sncbf", "car")]
    fig, axes = plt.subplots(1, 3, figsize=(13, 4))
    for ax, (name, robot) in zip(axes, panels):
        p, snap, peds = shown[(name, robot)]
        if name == "sncbf" and snap is not None:
            spec = controller_spec(name, robot)
            xs, ys, val = landscape(spec._models(robot)["barrier"], snap[0], snap[1], half=3.0, n=61)
            ax.contourf(xs, ys, val, levels=np.linspace(0, 1, 11), cmap="viridis", alpha=0.8)
            ax.contour(xs, ys, val, levels=[1e-6, 0.999], colors=["r", "w"], linewidths=1)
        at = snap[1] if snap is not None else peds  # pedestrians when the robot met the gap
        for h in at:
            ax.add_patch(plt.Circle(h[-1, :2], CrowdConfig.radius, fill=False, color="k"))
        ax.plot(p[:, 0], p[:, 1], "r-", lw=2)
        ax.set_title(f"{name.upper()} ({robot})")
        ax.set_xlim(-3.5, 7)
        ax.set_ylim(-3, 3)
        ax.set_aspect("equal")
    fig.tight_layout()
    _save(fig, path)


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())