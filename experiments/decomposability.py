"""Sequential decomposability (paper Sec. IV, Fig. 3): CoSM, CSM and ICSM, trained among
6 pedestrians, tested among 6 to 600.

    python -m experiments.decomposability [--full] [--seed 0]

Per seed: ORCA crowds of 6 pedestrians in the density study's "crossing" arena (no
robot) give the training windows; each model (models.crowd_predictors, similar
parameter budgets) is fitted to predict every pedestrian's next state; fresh crowds
of 6, 12, 30, 60, 120, 300 and 600 pedestrians give the test errors at 1 and 5 steps
ahead (training.crowd_prediction: Definition 1's max-norm, and the mean
per-pedestrian error), beside constant velocity. Seeds run in parallel (--workers).
Writes results/decomposability/<name>/: errors.csv, summary.json (mean and std over
seeds, parameter counts, provenance), table.txt, fig3_trajectories.png (predicted
against true paths at N = 15, one panel per model) and fig3_error.png (error against
density, std shading), in one piece.
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

import sncbf_mj  # noqa: F401
from sncbf_mj.common.cli import parse_dataclass, run_command
from sncbf_mj.common.io import StagedRun, git_hash, write_atomic, write_csv_atomic, write_json_atomic
from sncbf_mj.common.paths import RESULTS_DIR
from sncbf_mj.common.validation import check_int
from sncbf_mj.common.provenance import provenance
from sncbf_mj.evaluation.executors import get_executor
from sncbf_mj.models.crowd_predictors import PREDICTORS, PredictorConfig, make_predictor, parameter_count
from sncbf_mj.render.plots import plot_prediction_errors, plot_predicted_paths
from sncbf_mj.training.crowd_prediction import FitConfig, errors, fit_predictor, rollout, simulate_crowd, windows

TEST_DENSITIES = (6, 12, 30, 60, 120, 300, 600)
HORIZONS = (1, 5)


@dataclass(frozen=True)
class Args:
    seed: int = 0
    """First seed; seeds are seed .. seed + seeds - 1 (each: data, model init, test crowds)."""
    seeds: int = 5
    densities: tuple[int, ...] = TEST_DENSITIES
    train_pedestrians: int = 6
    train_episodes: int = 40
    """Training crowds per seed, each `episode_steps` control periods."""
    episode_steps: int = 300
    test_episodes: int = 1
    """Test crowds per density and seed."""
    test_steps: int = 120
    start_stride: int = 10
    """A rollout starts every this many steps of a test crowd."""
    fit: FitConfig = dataclasses.field(default_factory=FitConfig)
    model: PredictorConfig = dataclasses.field(default_factory=PredictorConfig)
    full: bool = False
    """Paper scale: 200 training crowds, 5000 fit steps, 3 test crowds per density."""
    workers: int = 2
    name: str = ""
    """Run folder under results/decomposability/ (default: "default" or "full")."""
    progress: bool = True

    def __post_init__(self):
        for f in ("seeds", "train_pedestrians", "train_episodes", "episode_steps",
                  "test_episodes", "test_steps", "start_stride", "workers"):
            check_int(f"--{f.replace('_', '-')}", getattr(self, f), low=1)
        for n in self.densities:
            check_int("--densities", n, low=1)
        if self.test_steps <= self.model.history_len + max(HORIZONS):
            raise ValueError(f"--test-steps {self.test_steps} leaves no room for a history of "
                             f"{self.model.history_len} and a {max(HORIZONS)}-step horizon")

    def resolved(self) -> "Args":
        if not self.full:
            return self
        return dataclasses.replace(self, train_episodes=200, test_episodes=3, full=False,
                                   fit=dataclasses.replace(self.fit, steps=5000),
                                   name=self.name or "full")


def run_seed(job: tuple[Args, int]) -> dict:
    """One seed: fit every model, then its errors at every density and horizon."""
    a, seed = job
    torch.set_num_threads(1)
    rng = np.random.default_rng(seed)
    k = a.model.history_len
    train = [simulate_crowd(a.train_pedestrians, a.episode_steps, rng) for _ in range(a.train_episodes)]
    parts = [windows(s, k) for s in train]
    hist, nxt = np.concatenate([p[0] for p in parts]), np.concatenate([p[1] for p in parts])
    tests = {n: [simulate_crowd(n, a.test_steps, rng) for _ in range(a.test_episodes)]
             for n in a.densities}
    starts = range(k - 1, a.test_steps - max(HORIZONS), a.start_stride)
    rows, curves, models = [], {}, {}
    for name in PREDICTORS:
        model = make_predictor(name, a.model)
        t0 = time.perf_counter()
        curves[name] = fit_predictor(model, hist, nxt, a.fit, torch.Generator().manual_seed(seed))
        fit_s = time.perf_counter() - t0
        models[name] = model
        for n, crowds in tests.items():
            per = [errors(model, s, k, starts, HORIZONS) for s in crowds]
            for hz in HORIZONS:
                rows.append({"seed": seed, "model": name, "pedestrians": n, "horizon": hz,
                             "max_norm": float(np.mean([p[hz]["max_norm"] for p in per])),
                             "mean_error": float(np.mean([p[hz]["mean_error"] for p in per])),
                             "fit_s": fit_s, "parameters": parameter_count(model)})
    paths = None
    if seed == a.seed:  # Fig. 3 (middle): one crowd of 15, 20 steps ahead, every model
        crowd = simulate_crowd(15, k + 25, np.random.default_rng(10_000 + seed))
        paths = {"true": crowd[k - 1:k + 20].tolist(),
                 **{name: rollout(m, crowd, k - 1, 20, k).tolist() for name, m in models.items()}}
    return {"rows": rows, "curves": curves, "paths": paths, "train_windows": int(len(hist))}


def summarise(rows: list[dict]) -> dict:
    out: dict = {}
    for r in rows:
        out.setdefault(r["model"], {}).setdefault(str(r["pedestrians"]), {}).setdefault(
            f"h{r['horizon']}", {"max_norm": [], "mean_error": []})
        cell = out[r["model"]][str(r["pedestrians"])][f"h{r['horizon']}"]
        cell["max_norm"].append(r["max_norm"])
        cell["mean_error"].append(r["mean_error"])
    for by_n in out.values():
        for by_h in by_n.values():
            for cell in by_h.values():
                for m in ("max_norm", "mean_error"):
                    v = np.asarray(cell[m])
                    cell[m] = {"mean": float(v.mean()), "std": float(v.std()), "seeds": len(v)}
    return out


def text_table(summary: dict, densities) -> str:
    lines = []
    for hz in HORIZONS:
        for metric in ("max_norm", "mean_error"):
            lines.append(f"\n{metric} at {hz} step(s) ahead (mean ± std over seeds)")
            lines.append(f"{'model':<18}" + "".join(f"{n:>15d}" for n in densities))
            for model, by_n in summary.items():
                cells = [by_n[str(n)][f"h{hz}"][metric] for n in densities]
                lines.append(f"{model:<18}" + "".join(f"{c['mean']:.4f}±{c['std']:.4f}".rjust(15)
                                                      for c in cells))
    return "\n".join(lines)


def ordering(summary: dict, densities, train_n: int) -> dict:
    """Does ICSM < CSM < CoSM hold (1-step mean error) above the training density, and
    do all three beat constant velocity at it?"""
    m = lambda model, n: summary[model][str(n)]["h1"]["mean_error"]["mean"]  # noqa: E731
    above = [n for n in densities if n > train_n]
    return {"icsm<csm<cosm": {n: bool(m("icsm", n) < m("csm", n) < m("cosm", n)) for n in above},
            "all_beat_constant_velocity_at_training_density":
                {k: bool(m(k, train_n) < m("constant_velocity", train_n)) for k in ("cosm", "csm", "icsm")}
                if train_n in densities else {}}


def main(a: Args) -> dict:
    a = a.resolved()
    t0 = time.perf_counter()
    run = RESULTS_DIR / "decomposability" / (a.name or "default")
    seeds = list(range(a.seed, a.seed + a.seeds))
    with StagedRun(run, "--name") as stage:
        results = [None] * len(seeds)
        for i, res in get_executor("local")(run_seed, [(a, s) for s in seeds], a.workers):
            results[i] = res
            if a.progress:
                print(f"seed {seeds[i]} done ({time.perf_counter() - t0:.0f} s)")
        rows = [r for res in results for r in res["rows"]]
        summary = summarise(rows)
        order = ordering(summary, a.densities, a.train_pedestrians)
        params = {r["model"]: r["parameters"] for r in rows}
        text = text_table(summary, a.densities) + (
            f"\n\nparameters: {params}\nICSM < CSM < CoSM (1-step mean error) at: {order['icsm<csm<cosm']}"
            f"\nbeats constant velocity at {a.train_pedestrians}: "
            f"{order['all_beat_constant_velocity_at_training_density']}")
        write_csv_atomic(stage.dir / "errors.csv", rows)
        result = {"experiment": "decomposability", "summary": summary, "ordering": order,
                  "parameters": params, "learning_curves": {s: r["curves"] for s, r in zip(seeds, results)},
                  "train_windows": results[0]["train_windows"], "args": dataclasses.asdict(a),
                  "git": git_hash(), "wall_s": time.perf_counter() - t0}
        result["provenance"] = provenance("experiments.decomposability", a, result)
        write_json_atomic(stage.dir / "summary.json", result)
        write_atomic(stage.dir / "table.txt", (text + "\n").encode())
        plot_predicted_paths(stage.dir / "fig3_trajectories.png", results[0]["paths"])
        plot_prediction_errors(stage.dir / "fig3_error.png", rows, HORIZONS)
    print(f"{text}\nwrote {run}/ in {result['wall_s']:.0f} s")
    return result


def parse_args(argv=None) -> Args:
    return parse_dataclass(Args, argv, __doc__)


if __name__ == "__main__":
    run_command(main, parse_args())