"""Boundary refinement (paper Sec. V.B, phase 2): check the barrier's boundary in MuJoCo.

Per round:
  1. take the `refine_candidates` training pairs in D_s that the model calls safe
     (B >= 0) with the lowest B: those nearest its zero level set; with
     `refine_pre_contact` K, also those of the last K periods before each collected
     contact;
  2. restore each pair's MuJoCo world state; a pair already in contact moves from D_s
     to D_u (its label flips);
  3. otherwise sample actions, predict next states with the learned dynamics, take the
     action with the largest predicted B, and simulate it in MuJoCo from the restored
     state for `refine_horizon` periods (re-choosing the best-B action every period);
     any contact with that pedestrian sends (x, h) and every state of the rollout to
     D_u. The paper's check is one period. With `refine_invariance`, (x, h) also joins
     D_u when even the best action's predicted B is <= 0 or the simulated end state has
     B <= 0 (the barrier's own invariance). With `refine_viability_horizon` H, (x, h)
     also joins D_u when no constant-action plan (the best action held, or one of a grid
     over the action box) avoids the pedestrian for H periods: a viability label from
     the simulator. With `refine_transitions`, a check that ends
     without contact gives the CBF term its simulated transitions: evidence that some
     action keeps a boundary state safe, which is what the online controller needs;
  4. retrain for `refine_epochs` (the pipeline does that).
Training stops by `stop_refining`: when the number of new unsafe samples has not reached
a new low for `refine_patience` rounds, or hits zero.
"""
from __future__ import annotations

import numpy as np
import torch
from tqdm import tqdm

from sncbf_mj.controllers.base import pairwise_barrier, to_action, uniform_actions
from sncbf_mj.controllers.privileged_planner import plan_library
from sncbf_mj.models.barrier import SNCBF
from sncbf_mj.models.bmacbf import neighbour_set
from sncbf_mj.models.dynamics import DynamicsModel
from sncbf_mj.scenarios.navigation import NavigationEnv, WorldState
from sncbf_mj.training.barrier_data import PairData
from sncbf_mj.training.trainer import Trainer, _f32


@torch.no_grad()
def boundary_candidates(trainer: Trainer, pairs: PairData) -> np.ndarray:
    """Indices into `pairs` of the pairs to check: labelled safe and called safe
    (B >= 0), and either among the `refine_candidates` lowest B (those nearest the
    zero level set) or, with `refine_pre_contact` K, within K periods before a
    contact of their pedestrian in the collected trajectories.

    Ranking rather than a fixed band: after phase 1 the safe hinge leaves B close to
    gamma on most safe pairs, so a band would select pairs at random."""
    d, cfg = trainer.data, trainer.cfg
    rows = trainer.pair_rows[:len(pairs)]
    b = trainer.model(d.x[rows], d.h[rows]).numpy()
    ok = ~d.unsafe[rows].numpy() & (b >= 0)
    idx = np.flatnonzero(ok)
    lowest = idx[np.argsort(b[idx], kind="stable")[:cfg.refine_candidates]]
    return np.union1d(lowest, np.flatnonzero(ok & pre_contact(pairs, cfg.refine_pre_contact)))


def refine_round(trainer: Trainer, env: NavigationEnv, dynamics: DynamicsModel, pairs: PairData,
                 worlds: list[WorldState], progress: bool = True) -> dict:
    """One refinement round over the collected `pairs` (rows trainer.pair_rows); relabels
    and appends training pairs in trainer.data and logs the round in trainer.refine_log."""
    cfg = trainer.cfg
    cand = boundary_candidates(trainer, pairs)
    relabel = []  # rows of candidate pairs that move from D_s to D_u
    new_x, new_h = [], []  # states reached in MuJoCo that join D_u
    kept = []  # (x, h, x', h') of pairs that stayed collision-free
    in_contact, failed, left, dead_end, no_escape = 0, 0, 0, 0, 0
    plans = plan_library(env.robot, cfg.refine_viability_grid)
    rows = trainer.pair_rows[cand]
    lead = trainer.ego_lead
    # the history observed in the restored world: the pair's own, or (ego_lead 1)
    # the one a period newer, which is also what the online controller would score
    observed = trainer.data.h[rows] if lead == 0 else trainer.data.h2[rows]
    best = best_actions(trainer.model, dynamics, env, trainer.data.x[rows], observed,
                        cfg.refine_actions, trainer.gen) if len(cand) else []
    for c, (action, predicted_b) in tqdm(list(zip(cand, best)), desc="refine check",
                                         disable=not progress):
        j = int(pairs.pedestrian[c])
        env.set_world_state(worlds[int(pairs.world[c])])
        env.physics.uncull()
        if touching(env, j):
            in_contact += 1
            relabel.append(trainer.pair_rows[c])
            continue
        if cfg.refine_invariance and predicted_b <= 0:
            dead_end += 1  # even the best action is predicted to leave the safe set
            relabel.append(trainer.pair_rows[c])
            continue
        trail_x, trail_h, hit = rollout_best(trainer.model, dynamics, env, action, j,
                                             cfg.refine_horizon,
                                             cfg.refine_actions, trainer.gen)
        if lead == 1:  # pair each ego state with the history one period older
            trail_h = [pairs.h2[c], *trail_h[:-1]]
        obs_x, obs_h = trail_x[-1], trail_h[-1]
        if hit:
            failed += 1
            relabel.append(trainer.pair_rows[c])
            new_x += trail_x
            new_h += trail_h
        elif cfg.refine_invariance and _leaves_safe_set(trainer.model, obs_x, obs_h):
            left += 1
            relabel.append(trainer.pair_rows[c])
        elif cfg.refine_viability_horizon and not viable(
                env, worlds[int(pairs.world[c])], j, np.vstack([action[None], plans]),
                cfg.refine_viability_horizon):
            no_escape += 1
            relabel.append(trainer.pair_rows[c])
        elif cfg.refine_transitions:  # each period of the rollout is a transition
            xs, hs = [pairs.x[c], *trail_x], [pairs.h[c], *trail_h]
            kept += [(xs[t], hs[t], xs[t + 1], hs[t + 1]) for t in range(len(trail_x))]
    trainer.data.relabel_unsafe(np.array(relabel, dtype=int))
    trainer.data.add_unsafe(np.array(new_x).reshape(-1, pairs.x.shape[1]),
                         np.array(new_h).reshape(-1, *pairs.h.shape[1:]))
    if kept:
        trainer.data.add_transitions(*(np.array(v) for v in zip(*kept)))
    entry = {"round": len(trainer.refine_log) + 1, "candidates": int(len(cand)),
             "already_in_contact": in_contact, "best_action_collides": failed,
             "best_action_leaves_safe_set": left, "no_action_predicted_safe": dead_end,
             "no_escape_plan": no_escape,
             "new_unsafe": len(relabel) + len(new_x),
             "new_transitions": len(kept),
             "unsafe_total": trainer.data.unsafe_count()}
    trainer.refine_log.append(entry)
    return entry

@torch.no_grad()
def _leaves_safe_set(model: SNCBF, x: np.ndarray, h: np.ndarray) -> bool:
    return bool(model(_f32(x)[None], _f32(h)[None])[0] <= 0)



def viable(env: NavigationEnv, world: WorldState, pedestrian: int, plans: np.ndarray,
           horizon: int) -> bool:
    """Whether some constant-action plan of `plans` (P, m), simulated from `world` in
    MuJoCo, avoids `pedestrian` (-1: every obstacle) for `horizon` control periods.
    Stops at the first plan that does; leaves the env in some later state."""
    env.set_world_state(world)
    env.physics.uncull()
    if touching(env, pedestrian):
        return False
    for action in plans:
        env.set_world_state(world)
        env.physics.uncull()
        for _ in range(horizon):
            _, info = env.step(action)
            if pedestrian in info.colliders or (pedestrian < 0 and info.collision):
                break
        else:
            return True
    return False


def touching(env: NavigationEnv, pedestrian: int) -> bool:
    """Whether the robot touches `pedestrian`, or (pedestrian -1, a B-MA-CBF set) any."""
    if pedestrian >= 0:
        return env.touching(pedestrian)
    return any(env.touching(j) for j in range(env.n_movers))


def observed(model, obs, pedestrian: int) -> np.ndarray:
    """The model's obstacle input in `obs`: the pedestrian's history, or (pedestrian -1)
    the neighbour set of a pooled model (B-MA-CBF) around the robot."""
    if pedestrian >= 0:
        return obs.obstacles_world[pedestrian]
    return neighbour_set(obs.obstacles_world[:, -1], obs.ego[:2],
                         model.trained_with.sensing_radius, model.config.neighbours)


def pre_contact(pairs: PairData, periods: int) -> np.ndarray:
    """(S,) bool: pairs within `periods` control periods before a contact between the
    robot and the same pedestrian in the same episode (the contact's own pair excluded)."""
    out = np.zeros(len(pairs), dtype=bool)
    if periods <= 0 or not len(pairs):
        return out
    index = {k: i for i, k in enumerate(zip(pairs.episode, pairs.pedestrian, pairs.world))}
    for i in np.flatnonzero(pairs.unsafe2 & ~pairs.unsafe):  # the pair entering contact
        for back in range(periods):
            j = index.get((pairs.episode[i], pairs.pedestrian[i], pairs.world[i] - back))
            if j is None or pairs.unsafe[j]:
                break
            out[j] = True
    return out


def rollout_best(model: SNCBF, dynamics: DynamicsModel, env: NavigationEnv,
                 first_action: np.ndarray, pedestrian: int, horizon: int, n_actions: int,
                 gen: torch.Generator) -> tuple[list[np.ndarray], list[np.ndarray], bool]:
    """Apply `first_action`, then the best-B action for `horizon - 1` more periods.

    Returns the ego states and the pedestrian's histories after each period, up to
    and including the first period with a contact with `pedestrian`, and whether one
    occurred. Pedestrian -1 (a B-MA-CBF set): the neighbour sets, and any contact."""
    xs, hs = [], []
    action = first_action
    for t in range(horizon):
        obs, info = env.step(action)
        xs.append(obs.ego)
        hs.append(observed(model, obs, pedestrian))
        if pedestrian in info.colliders or (pedestrian < 0 and info.collision):
            return xs, hs, True
        if t + 1 < horizon:
            action = best_actions(model, dynamics, env, _f32(xs[-1][None]), _f32(hs[-1][None]),
                                  n_actions, gen)[0][0]
    return xs, hs, False


@torch.no_grad()
def best_actions(model: SNCBF, dynamics: DynamicsModel, env: NavigationEnv, x: torch.Tensor,
                 h: torch.Tensor, n_actions: int, gen: torch.Generator) -> list[tuple[np.ndarray, float]]:
    """Per pair, (the sampled action whose predicted next state has the largest
    B(x', h), that largest predicted B).

    x (C, n), h (C, k, 4). Candidates: n_actions uniform samples plus the stop action.
    B(x', h) is scored in the frame of x, the pose at which h was observed."""
    robot = env.robot
    C = len(x)
    acts = uniform_actions(robot, (C, n_actions), gen)
    stop = torch.stack([torch.as_tensor(robot.stop_action(xi.numpy()), dtype=torch.float32) for xi in x])
    acts = torch.cat([acts, stop[:, None]], dim=1)  # (C, A, m)
    A = acts.shape[1]
    xs = x[:, None].expand(C, A, x.shape[1]).reshape(C * A, -1)
    nxt = dynamics.predict(xs, acts.reshape(C * A, -1)).reshape(C, A, -1)
    b = pairwise_barrier(model, nxt, h[:, None], x[:, :3])[..., 0]  # (C, A)
    best_b, best = b.max(dim=1)
    return [(to_action(robot, acts[c, best[c]]), float(best_b[c])) for c in range(C)]


def stop_refining(refine_log: list[dict], patience: int) -> bool:
    """The stopping rule: no new unsafe samples, or `patience` rounds without a new
    lowest count of them."""
    counts = [e["new_unsafe"] for e in refine_log]
    since_best = len(counts) - 1 - int(np.argmin(counts))
    return counts[-1] == 0 or since_best >= patience
