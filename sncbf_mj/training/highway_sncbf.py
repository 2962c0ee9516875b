"""The highway's learned dynamics and SN-CBF, trained among 6 vehicles with the crowd's
pipeline (paper Sec. V): phase 1 on collected pairs with the three hinge losses
(training.trainer), phase 2 boundary refinement checked in MuJoCo.

Refinement, per round: the safe pairs with the lowest B >= 0, and those of the last
decisions before each collected contact, are restored from their saved world (the ego
at x, the traffic as it was); every meta-action is simulated, each followed by BRAKE or
IDLE for `refine_horizon` decisions in all; a pair from which no such plan keeps off its
vehicle moves to D_u, the collision-free first decisions join the CBF term's
transitions and (with `doomed_queries`) each doomed action's predicted next state joins
D_u. Rounds stop after a round that moves no pair, adds no doomed-action query and has no
on-policy episodes, or after `refine_rounds`.

The checkpoint (models.highway_checkpoint.save_highway) holds both networks, one file.
"""
from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np
import torch

from sncbf_mj.common.io import git_hash
from sncbf_mj.models.barrier import SNCBF, BarrierTraining, SNCBFConfig
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.scenarios.highway import HighwayEnv
from sncbf_mj.scenarios.meta_actions import BRAKE, IDLE, META_ACTIONS
from sncbf_mj.training.dynamics_fit import FitConfig, fit
from sncbf_mj.training.highway_data import HighwayDataConfig, collect_highway, driver_input, make_data_env
from sncbf_mj.training.losses import LossConfig
from sncbf_mj.training.rollouts import Rollouts
from sncbf_mj.training.trainer import PairTensors, TrainConfig, Trainer, quality

LENGTH_SCALE = 20.0  # [m] the barrier's position scale on the highway
VELOCITY_SCALE = 10.0  # [m/s] its velocity scale


@dataclass(frozen=True)
class HighwayTrainConfig:
    data: HighwayDataConfig = field(default_factory=HighwayDataConfig)
    train: TrainConfig = field(default_factory=lambda: TrainConfig(
        epochs=60, refine_rounds=3, refine_epochs=10, refine_candidates=400))
    loss: LossConfig = field(default_factory=lambda: LossConfig(kappa=0.3))
    """kappa 0.3 /s: over the 1 s decision the CBF term asks B(x') >= 0.7 B(x) (kappa 1
    would ask only B(x') >= 0, which propagates no danger backward in time)."""
    fit: FitConfig = field(default_factory=lambda: FitConfig(epochs=150, patience=15))
    refine_horizon: int = 3
    """Decisions a refinement check simulates (the first meta-action, then BRAKE or IDLE)."""
    pre_contact: int = 3
    """Also check the safe pairs of the last this many decisions before each contact."""
    doomed_queries: bool = True
    """Refinement also adds each doomed action's predicted next state x'_a, with the
    vehicle's history at the start, to D_u (False: only pairs with no escape move)."""
    onpolicy_episodes: int = 0
    """Per refinement round, episodes of the current SN-CBF controller among the training
    traffic, whose pairs join the data and the candidates (0: off, the paper's procedure,
    refining around the exploratory demonstrations only; docs/highway.md compares 60)."""
    seed: int = 0


def fit_highway_dynamics(rows, cfg: FitConfig, progress: bool = True):
    n = len(rows.state)
    data = Rollouts(rows.state, rows.action, rows.next_state, rows.episode,
                    np.zeros(n, dtype=int), np.zeros(n, dtype=int), robot="highway_car")
    model, history, _, held = fit(data, cfg, progress)
    with torch.no_grad():
        s, a, s2 = (torch.as_tensor(v, dtype=torch.float32) for v in (held.state, held.action, held.next_state))
        err = (model.predict(s, a) - s2)[:, :2].norm(dim=1)
    return model, {"rows": n, "held_out": len(held), "epochs": len(history),
                   "position_error_m": {"mean": float(err.mean()), "p95": float(err.quantile(0.95))}}


def action_outcomes(env: HighwayEnv, world, j: int, horizon: int) -> tuple[list, list]:
    """From `world`, each meta-action's fate with vehicle j: simulated for one decision,
    then followed by BRAKE or by IDLE for horizon - 1 more decisions.

    Returns (safe, doomed): safe, the (next state, history at the start) of every first
    action after which some follow-up keeps off j; doomed, the first actions that hit j
    or after which neither follow-up avoids it."""
    safe, doomed = [], []
    for a in range(len(META_ACTIONS)):
        env.set_world_state(world)
        h_now = env.observation().obstacles_world[j]
        obs, info = env.step(a)
        if j in info.colliders:
            doomed.append(a)
            continue
        ok = horizon == 1 or info.done
        after = env.get_world_state() if not ok else None
        for follow in () if ok else (BRAKE, IDLE):
            env.set_world_state(after)
            ok = True
            for _ in range(horizon - 1):
                _, info2 = env.step(follow)
                if j in info2.colliders:
                    ok = False
                    break
                if info2.done:
                    break
            if ok:
                break
        (safe.append((obs.ego, h_now)) if ok else doomed.append(a))
    return safe, doomed


def refine_candidates(trainer: Trainer, pairs, rows: np.ndarray, k: int, pre_contact: int) -> np.ndarray:
    """Indices (into `pairs`) of the safe pairs to check: the k with the lowest B >= 0,
    and every safe pair with the same vehicle in the `pre_contact` decisions before a
    contact in its episode."""
    d = trainer.data
    with torch.no_grad():
        b = trainer.model(d.x[rows], d.h[rows]).numpy()
    safe = ~d.unsafe[rows].numpy()
    low = np.flatnonzero(safe & (b >= 0))
    cand = set(low[np.argsort(b[low])][:k].tolist())
    if pre_contact:
        hits = np.flatnonzero(pairs.unsafe)
        key = {(int(pairs.episode[i]), int(pairs.pedestrian[i])): int(pairs.world[i]) for i in hits}
        for i in np.flatnonzero(safe):
            w = key.get((int(pairs.episode[i]), int(pairs.pedestrian[i])))
            if w is not None and 0 < w - pairs.world[i] <= pre_contact:
                cand.add(int(i))
    return np.array(sorted(cand), dtype=int)


def refine_round(trainer: Trainer, env: HighwayEnv, dynamics: DynamicsModel, worlds, pairs,
                 rows: np.ndarray, k: int, horizon: int, pre_contact: int, *,
                 doomed_queries: bool) -> dict:
    """One refinement round (module docstring); returns counts.

    Besides relabelling a pair whose every action is doomed, each doomed action's
    predicted next state (the learned dynamics' x'_a, the query the controller scores)
    joins D_u with the vehicle's history at the start: B(x'_a, h) must say no where
    the simulator says that action leads into vehicle j (only with `doomed_queries`)."""
    d = trainer.data
    cand = refine_candidates(trainer, pairs, rows, k, pre_contact)
    new_unsafe, tx, th, tx2, th2, qx, qh = [], [], [], [], [], [], []
    for c in cand:
        i = int(rows[c])
        world, j = worlds[int(pairs.world[c])], int(pairs.pedestrian[c])
        safe, doomed = action_outcomes(env, world, j, horizon)
        if not safe:
            new_unsafe.append(i)
        for x2, h2 in safe:
            tx.append(d.x[i].numpy())
            th.append(d.h[i].numpy())
            tx2.append(x2)
            th2.append(h2)
        if doomed and doomed_queries:
            env.set_world_state(world)
            obs = env.observation()
            u = np.array([driver_input(env, obs.ego, a)[0] for a in doomed])
            with torch.no_grad():
                pred = dynamics.predict(torch.as_tensor(obs.ego, dtype=torch.float32),
                                        torch.as_tensor(u, dtype=torch.float32)).numpy()
            qx += list(pred)
            qh += [obs.obstacles_world[j]] * len(doomed)
    if new_unsafe:
        d.relabel_unsafe(np.array(new_unsafe))
    if tx:
        d.add_transitions(np.array(tx), np.array(th), np.array(tx2), np.array(th2))
    if qx:
        d.add_unsafe(np.array(qx), np.array(qh))
    return {"checked": len(cand), "new_unsafe": len(new_unsafe), "transitions": len(tx),
            "doomed_queries": len(qx)}


def train_highway_sncbf(cfg: HighwayTrainConfig = HighwayTrainConfig(), progress: bool = True):
    """(dynamics, barrier, report)."""
    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    env = make_data_env(cfg.data)
    rows, pairs, terminal, worlds, stats = collect_highway(cfg.data, seed=cfg.seed,
                                                           progress=progress, env=env)
    dynamics, dyn_report = fit_highway_dynamics(rows, cfg.fit, progress)
    barrier = SNCBF(7, env.history_len, BarrierTraining(cfg.loss.gamma, cfg.data.sensing_radius),
                    SNCBFConfig())
    barrier.length_scale.fill_(LENGTH_SCALE)
    barrier.velocity_scale.fill_(VELOCITY_SCALE)
    data = PairTensors(pairs)
    data.has_next[torch.as_tensor(terminal)] = False
    barrier.set_ego_normalisation(data.x)
    trainer = Trainer(barrier, data, cfg.train, dt=env.config.decision_dt, loss=cfg.loss,
                      ego_lead=1, seed=cfg.seed)
    trainer.train_epochs(cfg.train.epochs, "initial", progress)
    log = []
    rows_idx = np.arange(len(pairs))
    for r in range(cfg.train.refine_rounds):
        onpolicy = {}
        if cfg.onpolicy_episodes:
            from sncbf_mj.controllers.highway_sncbf import HighwaySNCBFController
            ctrl = HighwaySNCBFController(dynamics, barrier, env.lanes_y)
            _, new, new_terminal, new_worlds, onpolicy = collect_highway(
                cfg.data, seed=cfg.seed + 1000 * (r + 1), progress=progress, env=env,
                controller=ctrl, episodes=cfg.onpolicy_episodes,
                episode_offset=cfg.data.episodes + r * cfg.onpolicy_episodes, desc=f"on-policy {r}")
            start = len(trainer.data)
            trainer.add_pairs(new)
            trainer.data.has_next[start:][torch.as_tensor(new_terminal)] = False
            pairs = pairs.concat(new, world_offset=len(worlds))
            worlds = worlds + new_worlds
            rows_idx = np.concatenate([rows_idx, trainer.pair_rows[-len(new):]]) if len(new) else rows_idx
        out = refine_round(trainer, env, dynamics, worlds, pairs, rows_idx,
                           cfg.train.refine_candidates, cfg.refine_horizon, cfg.pre_contact,
                           doomed_queries=cfg.doomed_queries)
        out["onpolicy_collisions"] = onpolicy.get("collisions")
        log.append({"round": r, **out})
        if progress:
            print(f"refinement round {r}: {out}")
        if out["new_unsafe"] == 0 and out["doomed_queries"] == 0 and not onpolicy:
            break
        trainer.train_epochs(cfg.train.refine_epochs, f"refine{r}", progress)
    report = {"data": stats, "dynamics": dyn_report, "refinement": log,
              "quality": quality(barrier, pairs, cfg.loss, env.config.decision_dt),
              "seconds": time.perf_counter() - t0, "seed": cfg.seed, "git": git_hash(),
              "config": asdict(cfg), "curve": trainer.history}
    return dynamics, barrier, report
