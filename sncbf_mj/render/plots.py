"""Figures of a training run: learning curves (paper Fig. 4) and the landscape (Fig. 2c)."""
from __future__ import annotations

import io
from pathlib import Path

import numpy as np
import torch

from sncbf_mj.scenarios.navigation import NavigationEnv, WorldState
from sncbf_mj.common.io import write_atomic
from sncbf_mj.models.landscape import landscape
from sncbf_mj.training.barrier_data import PairData
from sncbf_mj.models.barrier import SNCBF


def _save(fig, path: Path) -> None:
    import matplotlib.pyplot as plt
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    plt.close(fig)
    write_atomic(path, buf.getvalue())


def _plt():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def plot_learning(path: Path, history: list[dict], test_curve=()) -> None:
    """Paper Fig. 4: (with a test curve) the deployed controller's failure rate on fixed
    episodes against the epoch, above the loss terms per epoch on a log axis; the start
    of boundary refinement is marked."""
    plt = _plt()
    rows = 2 if test_curve else 1
    fig, axes = plt.subplots(rows, 1, figsize=(8, 3.2 * rows), sharex=True, squeeze=False)
    ep = np.arange(len(history))
    first_refine = next((i for i, h in enumerate(history) if h["phase"] != "initial"), None)
    if test_curve:
        ax = axes[0][0]
        ax.plot([t["epoch"] for t in test_curve], [t["failure_rate"] for t in test_curve],
                marker="o", color="C3")
        ax.set_ylim(-0.02, 1.02)
        ax.set_ylabel("test failure rate")
        ax.set_title("deployed controller on fixed test episodes (paper Fig. 4, plot 1)")
    ax = axes[-1][0]
    for k in ("safe", "unsafe", "cbf", "total"):
        ax.plot(ep, [max(h[k], 1e-8) for h in history], label=k)
    ax.set_yscale("log")
    ax.set_xlabel("epoch")
    ax.set_ylabel("loss term")
    ax.legend()
    for a in axes[:, 0]:
        if first_refine is not None:
            a.axvline(first_refine, color="k", ls="--", lw=1, label="boundary refinement")
    _save(fig, path)


def plot_landscape(path: Path, model: SNCBF, held: PairData, worlds: list[WorldState],
                   env: NavigationEnv) -> None:
    """Use the held-out world state with the most pedestrians within 3 m of the robot."""
    plt = _plt()
    ids, counts = np.unique(held.world, return_counts=True)
    w = int(ids[np.argmax(counts)])
    env.set_world_state(worlds[w])
    obs = env.observation()
    xs, ys, val = landscape(model, obs.ego, obs.obstacles_world)
    fig, ax = plt.subplots(figsize=(6, 5))
    cs = ax.contourf(xs, ys, val, levels=np.linspace(0, 1, 11), cmap="viridis")
    ax.contour(xs, ys, val, levels=[1e-6], colors="r", linewidths=1.5)
    fig.colorbar(cs, label="aggregated SN-CBF")
    r = env.config.crowd.radius
    for p in obs.obstacles_world:
        ax.plot(p[:, 0], p[:, 1], "w.-", lw=1, ms=3)
        ax.add_patch(plt.Circle(p[-1, :2], r, fill=False, color="w"))
    ax.plot(*obs.ego[:2], "r^", ms=10)
    ax.set_xlim(xs[0], xs[-1])
    ax.set_ylim(ys[0], ys[-1])
    ax.set_aspect("equal")
    ax.set_title(f"aggregated barrier, b = {model.trained_with.gamma:g} (red: zero level set)", fontsize=10)
    _save(fig, path)


def failure_by_seed(rows: list[dict], robot: str, controller: str) -> dict[int, list[float]]:
    """{pedestrians: [failure rate of each seed]} for one robot and controller row."""
    out: dict[int, dict[int, list[bool]]] = {}
    for r in rows:
        if r["robot"] == robot and r["controller"] == controller:
            out.setdefault(int(r["pedestrians"]), {}).setdefault(int(r["seed"]), []).append(
                not bool(r["success"]))
    return {n: [float(np.mean(v)) for v in by_seed.values()] for n, by_seed in sorted(out.items())}


def plot_density_study(path: Path, rows: list[dict], controllers: list[str] | None = None,
                       title: str = "failure rate against density (paper Fig. 5)") -> None:
    """One panel per robot: failure rate [0, 1] against pedestrians (log x), mean over
    seeds with +-1 std shading, one line per controller row."""
    plt = _plt()
    robots = list(dict.fromkeys(r["robot"] for r in rows))
    names = controllers or list(dict.fromkeys(r["controller"] for r in rows))
    fig, axes = plt.subplots(1, len(robots), figsize=(4.2 * len(robots), 3.6), squeeze=False)
    for ax, robot in zip(axes[0], robots):
        for c in names:
            curve = failure_by_seed(rows, robot, c)
            if not curve:
                continue
            ns = np.array(list(curve))
            mean = np.array([np.mean(v) for v in curve.values()])
            std = np.array([np.std(v) for v in curve.values()])
            line, = ax.plot(ns, mean, marker="o", ms=3, label=c)
            ax.fill_between(ns, np.clip(mean - std, 0, 1), np.clip(mean + std, 0, 1),
                            color=line.get_color(), alpha=0.2)
        ax.set_xscale("log")
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("pedestrians")
        ax.set_title(robot)
    axes[0][0].set_ylabel("failure rate")
    axes[0][-1].legend(fontsize=7, loc="upper left")
    import textwrap
    fig.suptitle("\n".join(textwrap.wrap(title, 45 * len(robots))), fontsize=10)
    fig.tight_layout()
    _save(fig, path)


def plot_predicted_paths(path: Path, paths: dict) -> None:
    """Fig. 3 (middle): one panel per model, true paths (grey) and predicted (colour).
    paths: {"true": (T, N, 4), model: (T, N, 4), ...} as nested lists."""
    plt = _plt()
    true = np.asarray(paths["true"])
    models = [m for m in paths if m != "true"]
    fig, axes = plt.subplots(1, len(models), figsize=(3.6 * len(models), 3.6), squeeze=False)
    for ax, m in zip(axes[0], models):
        pred = np.asarray(paths[m])
        for i in range(true.shape[1]):
            ax.plot(true[:, i, 0], true[:, i, 1], color="0.6", lw=2)
            ax.plot(np.r_[true[0, i, 0], pred[:, i, 0]], np.r_[true[0, i, 1], pred[:, i, 1]],
                    lw=1, color="C3")
        ax.set_title(m)
        ax.set_aspect("equal")
    axes[0][0].set_ylabel("y [m]  (grey: ORCA, red: predicted 2 s ahead)")
    fig.tight_layout()
    _save(fig, path)


def plot_prediction_errors(path: Path, rows: list[dict], horizons) -> None:
    """Fig. 3 (right): error against pedestrians (log x), mean over seeds with std shading;
    rows: horizons, columns: max-norm and mean per-pedestrian error."""
    plt = _plt()
    metrics = ("max_norm", "mean_error")
    fig, axes = plt.subplots(len(horizons), 2, figsize=(9, 3.2 * len(horizons)), squeeze=False)
    models = list(dict.fromkeys(r["model"] for r in rows))
    for i, hz in enumerate(horizons):
        for j, metric in enumerate(metrics):
            ax = axes[i][j]
            for m in models:
                sub = [r for r in rows if r["model"] == m and r["horizon"] == hz]
                ns = sorted({r["pedestrians"] for r in sub})
                vals = [[r[metric] for r in sub if r["pedestrians"] == n] for n in ns]
                mean, std = np.array([np.mean(v) for v in vals]), np.array([np.std(v) for v in vals])
                line, = ax.plot(ns, mean, marker="o", ms=3, label=m)
                ax.fill_between(ns, mean - std, mean + std, color=line.get_color(), alpha=0.2)
            ax.set_xscale("log")
            ax.set_title(f"{metric}, {hz} step(s) ahead")
            ax.set_xlabel("pedestrians")
    axes[0][0].legend(fontsize=7)
    fig.tight_layout()
    _save(fig, path)


def plot_rl_learning(path: Path, rows: list[dict], title: str, window: int = 200) -> None:
    """PPO's learning curve: the running mean (over `window` episodes, all envs) of the
    episode return and of the success rate against environment steps; a dashed line
    where the warm-up without pedestrians ends."""
    plt = _plt()
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    if not rows:
        axes[0].set_title(title)
        axes[0].text(0.5, 0.5, "no training episode has ended yet", ha="center",
                     transform=axes[0].transAxes)
        _save(fig, path)
        return
    steps = np.array([r["timesteps"] for r in rows])
    for ax, key, label in ((axes[0], "r", "episode return"), (axes[1], "is_success", "success rate")):
        v = np.array([float(r[key]) for r in rows])
        w = max(1, min(window, len(v)))
        run = np.convolve(v, np.ones(w) / w, mode="valid")
        ax.plot(steps[w - 1:], run, color="C0")
        ax.set_ylabel(f"{label}\n(mean of last {w} episodes)")
    main = [r["timesteps"] for r in rows if r.get("phase", "main") != "warmup"]
    if main and main[0] > steps[0]:  # the end of the warm-up among no pedestrians
        for ax in axes:
            ax.axvline(main[0], color="k", ls="--", lw=1)
        axes[1].text(main[0], 0.02, " pedestrians from here", fontsize=8)
    axes[1].set_ylim(-0.02, 1.02)
    axes[1].set_xlabel("environment steps")
    axes[0].set_title(title)
    _save(fig, path)


def plot_highway_learning(path: Path, curves: dict, sncbf_history: list[dict] | None = None,
                          window: int = 50) -> None:
    """Highway learning curves: each DQN's training-episode collision rate (moving
    average over `window` episodes) against decisions, one line per vehicle count
    ({count: rows of training.highway_dqn's curve}); with sncbf_history, a second panel
    of the SN-CBF hinge loss per epoch (all phases)."""
    plt = _plt()
    n_panels = 2 if sncbf_history else 1
    fig, axes = plt.subplots(1, n_panels, figsize=(5.2 * n_panels, 3.6), squeeze=False)
    ax = axes[0, 0]
    for n, rows in sorted(curves.items()):
        if not rows:
            continue
        col = np.array([r["collision"] for r in rows], dtype=float)
        k = min(window, len(col))
        smooth = np.convolve(col, np.ones(k) / k, mode="valid")
        steps = np.array([r["timesteps"] for r in rows])[k - 1:]
        ax.plot(steps, smooth, label=f"DQN, {n} vehicles")
    ax.set_xlabel("decisions (1 s each)")
    ax.set_ylabel(f"collision rate (last {window} episodes)")
    ax.set_ylim(0, 1)
    ax.legend(fontsize=8)
    ax.set_title("DQN training (exploration included)", fontsize=9)
    if sncbf_history:
        ax = axes[0, 1]
        ax.semilogy([r["total"] for r in sncbf_history])
        ax.set_xlabel("epoch (initial, then refinement rounds)")
        ax.set_ylabel("hinge loss")
        ax.set_title("SN-CBF training among 6 vehicles", fontsize=9)
    fig.tight_layout()
    _save(fig, path)


def plot_leaderboard(path: Path, board: list[dict], cell_columns: dict, first: str) -> None:
    """experiments.suite's leaderboard: per benchmark cell, each row's failure rate as a
    bar (the user's row `first` leftmost, in another colour)."""
    plt = _plt()
    cells = list(dict.fromkeys((r["benchmark"], *(r[k] for k in cell_columns[r["benchmark"]]))
                               for r in board))
    fig, axes = plt.subplots(1, len(cells), figsize=(3.2 * len(cells), 3.6), squeeze=False)
    for ax, cell in zip(axes[0], cells):
        rows = [r for r in board if (r["benchmark"], *(r[k] for k in cell_columns[r["benchmark"]])) == cell]
        names = [r["row"] for r in rows]
        colours = ["C3" if n.startswith(first) else "C0" for n in names]
        ax.bar(range(len(rows)), [r["failure_rate"] for r in rows], color=colours)
        ax.set_xticks(range(len(rows)), names, rotation=60, ha="right", fontsize=7)
        ax.set_ylim(0, 1)
        ax.set_title(" ".join(map(str, cell)), fontsize=9)
    axes[0][0].set_ylabel("failure rate")
    fig.tight_layout()
    _save(fig, path)
