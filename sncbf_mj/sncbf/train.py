"""Two-phase SN-CBF training (paper Sec. V.B): initial training, then boundary refinement.

Phase 1 minimises the three hinge losses on D_s, D_u and the transitions D.
Phase 2 repeats, per round:
  1. take the `refine_candidates` training pairs in D_s that the model calls safe
     (B >= 0) with the lowest B: those nearest its zero level set; with
     `refine_pre_contact` K, also those of the last K periods before each collected
     contact;
  2. restore each pair's MuJoCo world state; a pair already in contact moves from D_s
     to D_u (its label flips);
  3. otherwise sample actions, predict next states with the learned dynamics, take the
     action with the largest predicted B, and simulate it in MuJoCo from the restored
     state; on contact with that pedestrian, (x, h) moves to D_u and (x', h') joins it. With
     `refine_invariance`, (x, h) also joins D_u when even the best action's predicted
     B(x', h) is <= 0, or when the simulated (x', h') is collision-free but has B <= 0:
     either way the best action leaves the safe set, so x violates forward invariance
     (the controller would find no feasible action there). Over rounds this pushes the
     boundary back one step at a time;
     With `refine_horizon` H > 1 the check looks further ahead, against MuJoCo only:
     from the restored state the best-B action is applied for H control periods (re-
     chosen every period from the new state and history); any contact with that
     pedestrian sends (x, h) and every state of the rollout to D_u. The paper's check
     is H = 1. Unlike `refine_invariance` the label never depends on the model's own
     B <= 0, so errors in B do not feed back into the labels;
     With `refine_transitions`, a pair whose check ends without contact also gives the
     CBF term the check's simulated transitions, (x, h) -> (x', h') -> ... under the
     best-B actions.
     The nominal demonstrations only say where their own actions lead; these say that
     some action keeps a boundary state safe, which is what the online controller needs
     (forward invariance: a feasible action exists wherever B > 0);
  4. retrain for `refine_epochs`.
experiments.train_sncbf stops when the number of new unsafe samples has not reached a
new low for `--refine-patience` rounds (or hits zero).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass, field

import numpy as np
import torch
from tqdm import tqdm

from sncbf_mj.dynamics.model import DynamicsModel
from sncbf_mj.envs.navigation import NavigationEnv, WorldState
from sncbf_mj.sncbf.data import PairData
from sncbf_mj.sncbf.losses import LossConfig, total_loss
from sncbf_mj.sncbf.model import SNCBF


@dataclass(frozen=True)
class TrainConfig:
    epochs: int = 80
    """Phase 1 epochs."""
    steps_per_epoch: int = 50
    batch_size: int = 512
    unsafe_per_batch: int = 64
    """Extra pairs drawn from D_u in every batch (D_u is a few percent of the data)."""
    entering_per_batch: int = 64
    """Extra transitions from a safe pair into an unsafe one in every batch: the few
    transitions where the CBF condition decides how far the unsafe region reaches."""
    lr: float = 2e-3
    lr_final: float = 1.0
    """Cosine decay of the learning rate within each phase (initial training, each
    refinement round) down to lr * lr_final; 1.0: constant."""
    ref_jitter: tuple[float, float] = (0.3, 0.4)
    """Reference-frame augmentation: up to this offset [m] and rotation [rad]."""
    refine_rounds: int = 6
    """Largest number of refinement rounds."""
    refine_epochs: int = 12
    refine_candidates: int = 600
    """Safe pairs with the lowest B >= 0 checked per round."""
    refine_actions: int = 64
    """Sampled actions per candidate (the stop action is added)."""
    refine_invariance: bool = False
    """Also move (x, h) to D_u when the simulated next state under the best action
    stays collision-free but leaves the model's safe set (B(x', h') <= 0): the
    invariance half of the paper's check. False: the collision check alone."""
    refine_horizon: int = 1
    """Control periods the refinement check simulates under the best-B action (1: the
    paper's one-step check)."""
    refine_pre_contact: int = 0
    """Also check every safe pair (called safe by the model) of the last this many
    control periods before each contact in the collected trajectories (0: off)."""
    refine_transitions: bool = False
    """Add the simulated transitions of every collision-free refinement check (the
    best-B actions, up to refine_horizon periods) to the CBF term's transitions."""
    ego_lead: int = 0
    """DataConfig.ego_lead of the pairs: with 1, a pair's history is one period older
    than its ego state, and refinement checks pair rollouts the same way."""
    seed: int = 0
    loss: LossConfig = field(default_factory=LossConfig)


def _f32(a) -> torch.Tensor:
    return torch.as_tensor(np.asarray(a), dtype=torch.float32)


class PairTensors:
    """Training pairs as tensors; refinement relabels pairs, appends unsafe pairs without
    a next state and (optionally) simulated transitions."""

    def __init__(self, d: PairData):
        self.x, self.h, self.x2, self.h2 = _f32(d.x), _f32(d.h), _f32(d.x2), _f32(d.h2)
        self.unsafe = torch.as_tensor(d.unsafe, dtype=torch.bool)
        self.has_next = torch.ones(len(d), dtype=torch.bool)
        self.entering = torch.as_tensor(~d.unsafe & d.unsafe2, dtype=torch.bool)

    def __len__(self) -> int:
        return len(self.x)

    _FIELDS = ("x", "h", "x2", "h2", "unsafe", "has_next", "entering")

    def _append(self, **cols) -> np.ndarray:
        """Concatenate one tensor per field in _FIELDS; returns the new row indices."""
        start = len(self)
        for name in self._FIELDS:
            setattr(self, name, torch.cat([getattr(self, name), cols[name]]))
        return np.arange(start, len(self))

    def add_pairs(self, d: PairData) -> np.ndarray:
        """Append collected pairs (with next states); returns their row indices."""
        other = PairTensors(d)
        return self._append(**{name: getattr(other, name) for name in self._FIELDS})

    def add_unsafe(self, x: np.ndarray, h: np.ndarray) -> None:
        """Append unsafe pairs without a next state."""
        if len(x):
            x, h, n = _f32(x), _f32(h), len(x)
            self._append(x=x, h=h, x2=x, h2=h, unsafe=torch.ones(n, dtype=torch.bool),
                         has_next=torch.zeros(n, dtype=torch.bool),
                         entering=torch.zeros(n, dtype=torch.bool))

    def relabel_unsafe(self, rows: np.ndarray) -> None:
        """Move pairs from D_s to D_u (their transitions stay in D)."""
        self.unsafe[rows] = True
        self.entering[rows] = False

    def add_transitions(self, x: np.ndarray, h: np.ndarray, x2: np.ndarray, h2: np.ndarray) -> None:
        """Append safe pairs with a simulated next state (both ends collision-free)."""
        if len(x):
            n = len(x)
            self._append(x=_f32(x), h=_f32(h), x2=_f32(x2), h2=_f32(h2),
                         unsafe=torch.zeros(n, dtype=torch.bool),
                         has_next=torch.ones(n, dtype=torch.bool),
                         entering=torch.zeros(n, dtype=torch.bool))

    def unsafe_count(self) -> int:
        return int(self.unsafe.sum())


def jittered_ref(x: torch.Tensor, jitter: tuple[float, float], gen: torch.Generator) -> torch.Tensor:
    r = jitter[0] * torch.sqrt(torch.rand(len(x), generator=gen))
    a = 2 * torch.pi * torch.rand(len(x), generator=gen)
    dyaw = jitter[1] * (2 * torch.rand(len(x), generator=gen) - 1)
    return torch.stack([x[:, 0] + r * torch.cos(a), x[:, 1] + r * torch.sin(a), x[:, 2] + dyaw], 1)


class Trainer:
    """Owns the model, optimiser, data tensors and learning curves."""

    def __init__(self, model: SNCBF, data: PairTensors, cfg: TrainConfig):
        self.model, self.data, self.cfg = model, data, cfg
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
        self.history: list[dict] = []
        self.refine_log: list[dict] = []
        self.pair_rows = np.arange(len(data))
        """Tensor row of each collected pair (refinement appends rows in between)."""

    def add_pairs(self, d: PairData) -> None:
        self.pair_rows = np.concatenate([self.pair_rows, self.data.add_pairs(d)])

    def batch(self) -> torch.Tensor:
        d, cfg = self.data, self.cfg
        parts = [torch.randint(len(d), (cfg.batch_size,), generator=self.gen)]
        for mask, k in ((d.unsafe, cfg.unsafe_per_batch), (d.entering, cfg.entering_per_batch)):
            pool = torch.nonzero(mask).squeeze(1)
            if len(pool) and k:
                parts.append(pool[torch.randint(len(pool), (k,), generator=self.gen)])
        return torch.cat(parts)

    def train_epochs(self, epochs: int, phase: str, progress: bool = True) -> None:
        d, cfg, model = self.data, self.cfg, self.model
        model.train()
        total = max(epochs * cfg.steps_per_epoch - 1, 1)
        for epoch in tqdm(range(epochs), desc=f"SN-CBF {phase}", disable=not progress):
            sums = {}
            for step in range(cfg.steps_per_epoch):
                done = (epoch * cfg.steps_per_epoch + step) / total
                scale = cfg.lr_final + (1 - cfg.lr_final) * 0.5 * (1 + np.cos(np.pi * done))
                for group in self.opt.param_groups:
                    group["lr"] = cfg.lr * scale
                i = self.batch()
                x, x2 = d.x[i], d.x2[i]
                b = model(x, d.h[i], jittered_ref(x, cfg.ref_jitter, self.gen))
                b2 = model(x2, d.h2[i], jittered_ref(x2, cfg.ref_jitter, self.gen))
                loss, terms = total_loss(b, d.unsafe[i], b2, d.has_next[i], cfg.loss)
                self.opt.zero_grad()
                loss.backward()
                self.opt.step()
                for k, v in terms.items():
                    sums[k] = sums.get(k, 0.0) + v / cfg.steps_per_epoch
            self.history.append({"epoch": len(self.history), "phase": phase, **sums})
        model.eval()

    # -- phase 2 -------------------------------------------------------------------
    @torch.no_grad()
    def boundary_candidates(self, pairs: PairData) -> np.ndarray:
        """Indices into `pairs` of the pairs to check: labelled safe and called safe
        (B >= 0), and either among the `refine_candidates` lowest B (those nearest the
        zero level set) or, with `refine_pre_contact` K, within K periods before a
        contact of their pedestrian in the collected trajectories.

        Ranking rather than a fixed band: after phase 1 the safe hinge leaves B close to
        gamma on most safe pairs, so a band would select pairs at random."""
        d = self.data
        rows = self.pair_rows[:len(pairs)]
        b = self.model(d.x[rows], d.h[rows]).numpy()
        ok = ~d.unsafe[rows].numpy() & (b >= 0)
        idx = np.flatnonzero(ok)
        lowest = idx[np.argsort(b[idx], kind="stable")[:self.cfg.refine_candidates]]
        return np.union1d(lowest, np.flatnonzero(ok & pre_contact(pairs, self.cfg.refine_pre_contact)))

    def refine_round(self, env: NavigationEnv, dynamics: DynamicsModel, pairs: PairData,
                     worlds: list[WorldState], progress: bool = True) -> dict:
        """One refinement round over the collected `pairs` (rows self.pair_rows)."""
        cand = self.boundary_candidates(pairs)
        relabel = []  # rows of candidate pairs that move from D_s to D_u
        new_x, new_h = [], []  # states reached in MuJoCo that join D_u
        kept = []  # (x, h, x', h') of pairs that stayed collision-free
        in_contact, failed, left, dead_end = 0, 0, 0, 0
        rows = self.pair_rows[cand]
        lead = self.cfg.ego_lead
        # the history observed in the restored world: the pair's own, or (ego_lead 1)
        # the one a period newer, which is also what the online controller would score
        observed = self.data.h[rows] if lead == 0 else self.data.h2[rows]
        best = best_actions(self.model, dynamics, env, self.data.x[rows], observed,
                            self.cfg.refine_actions, self.gen) if len(cand) else []
        for c, (action, predicted_b) in tqdm(list(zip(cand, best)), desc="refine check",
                                             disable=not progress):
            j = int(pairs.pedestrian[c])
            env.set_world_state(worlds[int(pairs.world[c])])
            env.physics.uncull()
            if robot_touches(env, j):
                in_contact += 1
                relabel.append(self.pair_rows[c])
                continue
            if self.cfg.refine_invariance and predicted_b <= 0:
                dead_end += 1  # even the best action is predicted to leave the safe set
                relabel.append(self.pair_rows[c])
                continue
            trail_x, trail_h, hit = rollout_best(self.model, dynamics, env, action, j,
                                                 self.cfg.refine_horizon,
                                                 self.cfg.refine_actions, self.gen)
            if lead == 1:  # pair each ego state with the history one period older
                trail_h = [pairs.h2[c], *trail_h[:-1]]
            obs_x, obs_h = trail_x[-1], trail_h[-1]
            if hit:
                failed += 1
                relabel.append(self.pair_rows[c])
                new_x += trail_x
                new_h += trail_h
            elif self.cfg.refine_invariance and self._leaves_safe_set(obs_x, obs_h):
                left += 1
                relabel.append(self.pair_rows[c])
            elif self.cfg.refine_transitions:  # each period of the rollout is a transition
                xs, hs = [pairs.x[c], *trail_x], [pairs.h[c], *trail_h]
                kept += [(xs[t], hs[t], xs[t + 1], hs[t + 1]) for t in range(len(trail_x))]
        self.data.relabel_unsafe(np.array(relabel, dtype=int))
        self.data.add_unsafe(np.array(new_x).reshape(-1, pairs.x.shape[1]),
                             np.array(new_h).reshape(-1, *pairs.h.shape[1:]))
        if kept:
            self.data.add_transitions(*(np.array(v) for v in zip(*kept)))
        entry = {"round": len(self.refine_log) + 1, "candidates": int(len(cand)),
                 "already_in_contact": in_contact, "best_action_collides": failed,
                 "best_action_leaves_safe_set": left, "no_action_predicted_safe": dead_end,
                 "new_unsafe": len(relabel) + len(new_x),
                 "new_transitions": len(kept),
                 "unsafe_total": self.data.unsafe_count()}
        self.refine_log.append(entry)
        return entry

    @torch.no_grad()
    def _leaves_safe_set(self, x: np.ndarray, h: np.ndarray) -> bool:
        return bool(self.model(_f32(x)[None], _f32(h)[None])[0] <= 0)

    def snapshot(self) -> dict:
        return {"model": copy.deepcopy(self.model.state_dict()),
                "opt": copy.deepcopy(self.opt.state_dict()), "history": list(self.history),
                "refine_log": list(self.refine_log), "gen": self.gen.get_state(),
                "pair_rows": self.pair_rows.copy()}

    def restore(self, snap: dict) -> None:
        self.model.load_state_dict(snap["model"])
        self.opt.load_state_dict(snap["opt"])
        self.history, self.refine_log = list(snap["history"]), list(snap["refine_log"])
        self.gen.set_state(snap["gen"])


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


def robot_touches(env: NavigationEnv, pedestrian: int) -> bool:
    """Whether the restored world has a robot-pedestrian contact with `pedestrian`."""
    d, idx = env.data, env.physics.index
    if d.ncon == 0:
        return False
    pair = d.contact.geom
    ped = idx.pedestrian_of_geom[pair]
    robot = idx.is_robot_geom[pair]
    hit = (robot[:, 0] & (ped[:, 1] == pedestrian)) | (robot[:, 1] & (ped[:, 0] == pedestrian))
    return bool(hit.any())


def rollout_best(model: SNCBF, dynamics: DynamicsModel, env: NavigationEnv,
                 first_action: np.ndarray, pedestrian: int, horizon: int, n_actions: int,
                 gen: torch.Generator) -> tuple[list[np.ndarray], list[np.ndarray], bool]:
    """Apply `first_action`, then the best-B action for `horizon - 1` more periods.

    Returns the ego states and the pedestrian's histories after each period, up to
    and including the first period with a contact with `pedestrian`, and whether one
    occurred."""
    xs, hs = [], []
    action = first_action
    for t in range(horizon):
        obs, info = env.step(action)
        xs.append(obs.ego)
        hs.append(obs.pedestrians_world[pedestrian])
        if pedestrian in info.colliders:
            return xs, hs, True
        if t + 1 < horizon:
            action = best_actions(model, dynamics, env, _f32(xs[-1][None]), _f32(hs[-1][None]),
                                  n_actions, gen)[0][0]
    return xs, hs, False


@torch.no_grad()
def best_actions(model: SNCBF, dynamics: DynamicsModel, env: NavigationEnv, x: torch.Tensor,
                 h: torch.Tensor, n_actions: int, gen: torch.Generator) -> list[np.ndarray]:
    """Per pair, (the sampled action whose predicted next state has the largest
    B(x', h), that largest predicted B).

    x (C, n), h (C, k, 4). Candidates: n_actions uniform samples plus the stop action.
    B(x', h) is scored in the frame of x, the pose at which h was observed."""
    robot = env.robot
    lo = torch.as_tensor(robot.action_low, dtype=torch.float32)
    hi = torch.as_tensor(robot.action_high, dtype=torch.float32)
    C = len(x)
    acts = lo + (hi - lo) * torch.rand(C, n_actions, len(lo), generator=gen)
    stop = torch.stack([torch.as_tensor(robot.stop_action(xi.numpy()), dtype=torch.float32) for xi in x])
    acts = torch.cat([acts, stop[:, None]], dim=1)  # (C, A, m)
    A = acts.shape[1]
    xs = x[:, None].expand(C, A, x.shape[1]).reshape(C * A, -1)
    nxt = dynamics.predict(xs, acts.reshape(C * A, -1))  # (C*A, n)
    ref = xs[:, :3]
    ego = model.encode_ego(nxt, ref).reshape(C, A, -1)
    hist = model.encode_history(h, x[:, :3])[:, None]  # (C, 1, H)
    b = model.head_from(ego, hist)  # (C, A)
    best_b, best = b.max(dim=1)
    # back to float64 within the bounds: float32 sampling can round a hair past them
    return [(np.clip(acts[c, best[c]].double().numpy(), robot.action_low, robot.action_high),
             float(best_b[c])) for c in range(C)]


@torch.no_grad()
def quality(model: SNCBF, d: PairData, loss: LossConfig) -> dict:
    """Accuracy on safe and unsafe pairs and the CBF-violation fraction on transitions."""
    b = model(_f32(d.x), _f32(d.h)).numpy()
    b2 = model(_f32(d.x2), _f32(d.h2)).numpy()
    safe = ~d.unsafe
    viol = (b2 - b) / loss.dt + loss.kappa * b < 0
    return {"pairs": len(d), "safe_accuracy": float(np.mean(b[safe] > 0)) if safe.any() else None,
            "unsafe_accuracy": float(np.mean(b[d.unsafe] <= 0)) if d.unsafe.any() else None,
            "cbf_violation_fraction": float(np.mean(viol[safe])) if safe.any() else None}
