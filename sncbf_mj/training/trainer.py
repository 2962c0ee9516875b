"""SN-CBF training (paper Sec. V.B): the minibatch trainer both phases share.

Phase 1 (initial training) minimises the three hinge losses on D_s, D_u and the
transitions D; phase 2 (`training.refinement`) relabels and extends the data with
checks in MuJoCo and retrains with the same trainer. `TrainConfig`'s defaults are the
project's procedure; `PAPER_TRAINING` holds the paper's values of the settings that
differ (see training.pipeline.paper_procedure).
"""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.models.barrier import SNCBF
from sncbf_mj.controllers.base import pairwise_barrier, uniform_actions
from sncbf_mj.common.settings import with_overrides
from sncbf_mj.controllers.compositions import COMPOSITIONS
from sncbf_mj.training.barrier_data import PairData
from sncbf_mj.training.losses import LossConfig, total_loss


ONPOLICY_RULES = {**{name: COMPOSITIONS[name] for name in ("deployed", "paper")},
                  "paper_strict": with_overrides(COMPOSITIONS["paper"], {"filter": {
                      "tier": "margin", "margin": 1.0, "viability_horizon": 0.5}}),
                  "paper_margin": with_overrides(COMPOSITIONS["paper"], {"filter": {
                      "tier": "margin", "margin": 0.5}})}
"""TrainConfig.onpolicy_rule: the on-policy controller's rule by name."""

DECREASE_TARGETS = {
    "own": "each pedestrian's own best action: B(x, h) against max_u B(x'_u, h')",
    "joint": "the best action for the pedestrians of one scene together, asked of each "
             "pedestrian's own B: B(x, h) against max_u min(B(x'_u, h'), B(x'_u, h'_other)), "
             "which pulls a far pedestrian's B down to the near one's",
    "aggregate": "the same joint best action, asked of the scene's aggregate: "
                 "min(B(x, h), B(x, h_other)) against max_u min(B(x'_u, h'), B(x'_u, h'_other)), "
                 "the condition the deployed product of the B_i needs",
    "stop": "the stop action's successor for every pedestrian, a backup common to all of "
            "them: B(x, h) against B(f(x, u_stop), h'), so that braking keeps every B_i "
            "and a composition of any number of them keeps a common action"}
"""TrainConfig.decrease_target: what the decrease term compares, by name."""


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
    refine_horizon: int = 5
    """Control periods the refinement check simulates under the best-B action (1: the
    paper's one-step check)."""
    refine_pre_contact: int = 10
    """Also check every safe pair (called safe by the model) of the last this many
    control periods before each contact in the collected trajectories (0: off, the
    paper's boundary set only)."""
    refine_transitions: bool = True
    """Add the simulated transitions of every collision-free refinement check (the
    best-B actions, up to refine_horizon periods) to the CBF term's transitions."""
    refine_viability_horizon: int = 0
    """Also move to D_u every candidate that passes the check but from whose restored
    world no plan avoids its pedestrian for this many control periods: neither the
    best-B action held nor any constant action of a `refine_viability_grid`^m grid over
    the action box (the privileged planner's library). A viability label from the
    simulator (0: off)."""
    refine_viability_grid: int = 6
    """Values per action dimension of the viability plans' constant actions (the
    refinement check's and the labels')."""
    label_viability_horizon: int = 0
    """Before phase 1, move to D_u every collected safe pair from whose restored world no
    plan avoids its pedestrian for this many control periods (training.viability: each
    constant action of the grid held, or held for half and then the stop action; 0: off,
    contact labels only). With onpolicy_episodes, each round's on-policy pairs are
    labelled the same way, so the states where the controller ran out of escapes join
    D_u (counterexample mining)."""
    grade_viability_horizon: int = 0
    """Graded safe margins (LossConfig.grade_weight): before phase 1, each safe training
    pair within `grade_near` of its pedestrian gets the fraction of the constant actions
    of a `refine_viability_grid`^m grid that avoid the pedestrian's logged future for
    this many control periods through the learned dynamics
    (training.viability.escape_fractions), and its margin grade
    min(fraction / grade_full_fraction, 1), at least GRADE_FLOOR (0: off, every safe pair
    asks B >= gamma)."""
    grade_near: float = 1.0
    """[m] pairs whose pedestrian is farther (gap between the bodies) keep grade 1."""
    grade_full_fraction: float = 0.5
    """Escape fraction from which a pair's grade is 1."""
    refine_patience: int = 1
    """Stop refining after this many rounds without a new lowest count of new unsafe
    samples (1: stop as soon as the count stops falling)."""
    decrease_actions: int = 32
    """Actions per safe pair of the decrease term (LossConfig.decrease_weight): uniform
    samples over the action box and the stop action, through the learned dynamics."""
    decrease_target: str = "own"
    """What the decrease term compares (DECREASE_TARGETS): "own" (each pedestrian's own
    best action), "joint" (the best action for both pedestrians of a scene, asked of each
    one's own B), "aggregate" (the same, asked of min(B(x, h), B(x, h_other))) or "stop"
    (the stop action's successor only, one backup action for every pedestrian). A pair
    whose world has no other pedestrian's pair is its own sibling."""
    decrease_composed: int = 0
    """Under the "aggregate" target, this many more pedestrians in each decrease row's
    scene, transplanted from other safe pairs of the data (`transplant`: each one's
    histories moved rigidly from its own ego pose to this row's), so that the condition is
    asked of compositions denser than the training scene's from its own pairs (0: the
    scene's own pedestrians only)."""
    decrease_quantile: float = 1.0
    """The decrease term's B* over the sampled actions: this quantile of their successors'
    B (1: the best action's, the neural CBF literature's). Below 1, B* is what a share
    1 - q of the actions keeps, so that each pedestrian's barrier leaves room for the
    actions the others need (its admissible actions intersect in a crowd)."""
    onpolicy_episodes: int = 0
    """Per refinement round, episodes of the current SN-CBF controller in the training
    scene whose pairs join the data and the refinement candidates (0: off, the paper's
    procedure, which refines around the nominal demonstrations only)."""
    onpolicy_rule: str = "deployed"
    """The on-policy controller: "deployed" (controllers.compositions.DEPLOYED, the
    composition the studies deploy, so its near-misses are the ones refinement sees) or
    "paper" (the paper's B(x') > 0, nearest goal), "paper_margin" (the paper's controller
    under the margin tier at 0.5: B_agg(x') >= 0.5 first, falling back to B_agg(x') > 0)
    or "paper_strict" (margin 1.0 with the 0.5 s viability preference)."""

    def __post_init__(self):
        for name in ("epochs", "steps_per_epoch", "batch_size", "refine_actions", "refine_horizon",
                     "refine_patience", "decrease_actions"):
            check_int(f"TrainConfig.{name}", getattr(self, name), low=1)
        if self.label_viability_horizon:
            check_int("TrainConfig.label_viability_horizon", self.label_viability_horizon, low=2)
        for name in ("unsafe_per_batch", "entering_per_batch", "refine_rounds", "refine_epochs",
                     "refine_candidates", "refine_pre_contact", "onpolicy_episodes",
                     "refine_viability_horizon"):
            check_int(f"TrainConfig.{name}", getattr(self, name), low=0)
        check_int("TrainConfig.refine_viability_grid", self.refine_viability_grid, low=2)
        check_int("TrainConfig.grade_viability_horizon", self.grade_viability_horizon, low=0)
        check_real("TrainConfig.grade_near", self.grade_near, low=0.0)
        check_real("TrainConfig.grade_full_fraction", self.grade_full_fraction, low=0.0,
                   high=1.0, low_open=True)
        if self.decrease_target not in DECREASE_TARGETS:
            raise ValueError(f"TrainConfig.decrease_target={self.decrease_target!r}; choose one "
                             f"of {tuple(DECREASE_TARGETS)} (--decrease-target)")
        check_int("TrainConfig.decrease_composed", self.decrease_composed, low=0)
        if self.decrease_composed and self.decrease_target != "aggregate":
            raise ValueError(f"TrainConfig.decrease_composed={self.decrease_composed} asks the "
                             "condition of composed scenes, which only the \"aggregate\" target "
                             "does: set --decrease-target aggregate, or --decrease-composed 0")
        check_real("TrainConfig.decrease_quantile", self.decrease_quantile, low=0.0, high=1.0,
                   low_open=True)
        if self.decrease_quantile < 1 and self.decrease_target == "stop":
            raise ValueError(f"TrainConfig.decrease_quantile={self.decrease_quantile} ranks "
                             "sampled actions, which the \"stop\" target has one of: set "
                             "--decrease-quantile 1, or another --decrease-target")
        if self.onpolicy_rule not in ONPOLICY_RULES:
            raise ValueError(f"TrainConfig.onpolicy_rule={self.onpolicy_rule!r}; choose one of "
                             f"{tuple(ONPOLICY_RULES)} (--onpolicy-rule)")
        check_real("TrainConfig.lr", self.lr, low=0.0, low_open=True)
        check_real("TrainConfig.lr_final", self.lr_final, low=0.0, high=1.0)
        for i, v in enumerate(self.ref_jitter):
            check_real(f"TrainConfig.ref_jitter[{i}]", v, low=0.0)

PAPER_TRAINING = dict(refine_horizon=1, refine_pre_contact=0, refine_transitions=False)
"""The paper's values of the TrainConfig settings whose defaults extend its procedure."""


def _f32(a) -> torch.Tensor:
    return torch.as_tensor(np.asarray(a), dtype=torch.float32)


def sibling_rows(world: np.ndarray, pedestrian: np.ndarray) -> np.ndarray:
    """(S,) for pairs with world-state index `world` (S,) and pedestrian `pedestrian` (S,):
    the row of the next pair of another pedestrian in the same world state, cyclically
    (the other one of two), or -1 where the world has no other pedestrian's pair."""
    order = np.lexsort((pedestrian, world))
    w = world[order]
    first = np.r_[True, w[1:] != w[:-1]]
    last = np.r_[w[1:] != w[:-1], True]
    group_start = order[np.maximum.accumulate(np.where(first, np.arange(len(w)), 0))]
    nxt = np.where(last, group_start, np.r_[order[1:], -1])
    out = np.empty(len(world), dtype=np.int64)
    out[order] = np.where(first & last, -1, nxt)
    return out


class PairTensors:
    """Training pairs as tensors; refinement relabels pairs, appends unsafe pairs without
    a next state and (optionally) simulated transitions."""

    def __init__(self, d: PairData):
        self.x, self.h, self.x2, self.h2 = _f32(d.x), _f32(d.h), _f32(d.x2), _f32(d.h2)
        self.unsafe = torch.as_tensor(d.unsafe, dtype=torch.bool)
        self.has_next = torch.ones(len(d), dtype=torch.bool)
        self.entering = torch.as_tensor(~d.unsafe & d.unsafe2, dtype=torch.bool)
        self.grade = torch.ones(len(d))
        """(S,) safe-margin grade in (0, 1] (LossConfig.grade_weight; 1: ungraded)."""
        self.sibling = torch.as_tensor(sibling_rows(d.world, d.pedestrian), dtype=torch.long)
        """(S,) row of another pedestrian's pair in the same world state (-1: none)."""

    def __len__(self) -> int:
        return len(self.x)

    _FIELDS = ("x", "h", "x2", "h2", "unsafe", "has_next", "entering", "grade", "sibling")

    def _append(self, **cols) -> np.ndarray:
        """Concatenate one tensor per field in _FIELDS; returns the new row indices."""
        start = len(self)
        for name in self._FIELDS:
            setattr(self, name, torch.cat([getattr(self, name), cols[name]]))
        return np.arange(start, len(self))

    def add_pairs(self, d: PairData) -> np.ndarray:
        """Append collected pairs (with next states); returns their row indices."""
        other = PairTensors(d)
        start = len(self)
        other.sibling = torch.where(other.sibling >= 0, other.sibling + start, other.sibling)
        return self._append(**{name: getattr(other, name) for name in self._FIELDS})

    def add_unsafe(self, x: np.ndarray, h: np.ndarray) -> None:
        """Append unsafe pairs without a next state."""
        if len(x):
            x, h, n = _f32(x), _f32(h), len(x)
            self._append(x=x, h=h, x2=x, h2=h, unsafe=torch.ones(n, dtype=torch.bool),
                         has_next=torch.zeros(n, dtype=torch.bool),
                         entering=torch.zeros(n, dtype=torch.bool), grade=torch.ones(n),
                         sibling=torch.full((n,), -1, dtype=torch.long))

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
                         entering=torch.zeros(n, dtype=torch.bool), grade=torch.ones(n),
                         sibling=torch.full((n,), -1, dtype=torch.long))

    def unsafe_count(self) -> int:
        return int(self.unsafe.sum())


def jittered_ref(x: torch.Tensor, jitter: tuple[float, float], gen: torch.Generator) -> torch.Tensor:
    r = jitter[0] * torch.sqrt(torch.rand(len(x), generator=gen))
    a = 2 * torch.pi * torch.rand(len(x), generator=gen)
    dyaw = jitter[1] * (2 * torch.rand(len(x), generator=gen) - 1)
    return torch.stack([x[:, 0] + r * torch.cos(a), x[:, 1] + r * torch.sin(a), x[:, 2] + dyaw], 1)


def transplant(h: torch.Tensor, source: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """(R, k, 4) world-frame histories h (position [m], velocity [m/s]) observed from ego
    states `source` (R, n), moved rigidly so that they stand to ego states `target` (R, n)
    as they stood to `source`: the same relative positions and velocities in the ego's
    frame (x, y, yaw are the states' first three entries)."""
    dyaw = (target[:, 2] - source[:, 2])[:, None]
    c, s = torch.cos(dyaw), torch.sin(dyaw)

    def rotate(v: torch.Tensor) -> torch.Tensor:
        return torch.stack([c * v[..., 0] - s * v[..., 1], s * v[..., 0] + c * v[..., 1]], dim=-1)

    return torch.cat([rotate(h[..., :2] - source[:, None, :2]) + target[:, None, :2],
                      rotate(h[..., 2:4])], dim=-1)


class Trainer:
    """Owns the model, optimiser, data tensors and learning curves.

    dt [s]: the scenario's control period (the CBF term's finite difference); ego_lead:
    the data's DataConfig.ego_lead (refinement pairs its rollouts the same way); loss:
    the objective; seed: the minibatch and augmentation randomness; dynamics and robot:
    the learned dynamics and the robot whose actions they take (the decrease term's)."""

    def __init__(self, model: SNCBF, data: PairTensors, cfg: TrainConfig, *, dt: float,
                 loss: LossConfig = LossConfig(), ego_lead: int = 0, seed: int = 0,
                 dynamics=None, robot=None):
        if loss.decrease_weight and (dynamics is None or robot is None):
            raise ValueError("LossConfig.decrease_weight > 0 needs the learned dynamics and the "
                             "robot (Trainer(..., dynamics=, robot=))")
        self.model, self.data, self.cfg = model, data, cfg
        self.loss, self.dt, self.ego_lead = loss, dt, ego_lead
        self.dynamics, self.robot = dynamics, robot
        self.gen = torch.Generator().manual_seed(seed)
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

    def train_epochs(self, epochs: int, phase: str, progress: bool = True,
                     after_epoch=None) -> None:
        """`epochs` epochs of cosine-decayed Adam; after_epoch(i), if given, runs after
        epoch i (0-based) of this call (e.g. a test of the controller)."""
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
                ref = jittered_ref(x, cfg.ref_jitter, self.gen)
                b = model(x, d.h[i], ref)
                b2 = model(x2, d.h2[i], jittered_ref(x2, cfg.ref_jitter, self.gen))
                best_rows = b_best = b_decrease = None
                if self.loss.decrease_weight:
                    best_rows = torch.nonzero(d.has_next[i] & ~d.unsafe[i]).squeeze(1)
                    scene = self.decrease_scene(i[best_rows])
                    b_best = self.best_next_barrier(i[best_rows], scene)
                    b_decrease = self.decreasing_barrier(i[best_rows], b[best_rows],
                                                         ref[best_rows], scene)
                loss, terms = total_loss(b, d.unsafe[i], b2, d.has_next[i], self.loss, self.dt,
                                         b_best, best_rows, d.grade[i], b_decrease)
                self.opt.zero_grad()
                loss.backward()
                self.opt.step()
                for k, v in terms.items():
                    sums[k] = sums.get(k, 0.0) + v / cfg.steps_per_epoch
            self.history.append({"epoch": len(self.history), "phase": phase, **sums})
            if after_epoch is not None:
                after_epoch(epoch)
        model.eval()

    def sibling_of(self, rows: torch.Tensor) -> torch.Tensor:
        """(R,) the row of another pedestrian's pair in the world of each of `rows`, or
        the row itself where there is none."""
        sib = self.data.sibling[rows]
        return torch.where(sib >= 0, sib, rows)

    def decrease_scene(self, rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(histories h, next histories h'), each (R, P, k, 4), of the pedestrians whose B
        the decrease term takes together at data rows `rows`: the row's own first; under
        the "joint" and "aggregate" targets its sibling's (`sibling_of`); then
        cfg.decrease_composed pedestrians transplanted from random safe pairs with a next
        state (`transplant`)."""
        d, cfg = self.data, self.cfg
        hs, h2s = [d.h[rows]], [d.h2[rows]]
        if cfg.decrease_target in ("joint", "aggregate"):
            sib = self.sibling_of(rows)
            hs.append(d.h[sib])
            h2s.append(d.h2[sib])
        if cfg.decrease_composed and len(rows):
            pool = torch.nonzero(d.has_next & ~d.unsafe).squeeze(1)
            donors = pool[torch.randint(len(pool), (len(rows), cfg.decrease_composed),
                                        generator=self.gen)]
            for k in range(cfg.decrease_composed):
                src, dst = d.x[donors[:, k]], d.x[rows]
                hs.append(transplant(d.h[donors[:, k]], src, dst))
                h2s.append(transplant(d.h2[donors[:, k]], src, dst))
        return torch.stack(hs, dim=1), torch.stack(h2s, dim=1)

    def decreasing_barrier(self, rows: torch.Tensor, b: torch.Tensor, ref: torch.Tensor,
                           scene: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """(R,) the B the decrease term asks to keep, at data rows `rows` whose own B(x, h)
        in frame `ref` (R, 3) is `b` (R,): `b` itself, or under the "aggregate" target the
        smallest B over the row's scene (`decrease_scene`, or `scene` as it returned) in
        the same frame."""
        if self.cfg.decrease_target != "aggregate":
            return b
        h = (scene if scene is not None else self.decrease_scene(rows))[0][:, 1:]
        if not h.shape[1]:
            return b
        others = pairwise_barrier(self.model, self.data.x[rows][:, None], h, ref)[:, 0]
        return torch.minimum(b, others.min(dim=1).values)

    def best_next_barrier(self, rows: torch.Tensor,
                          scene: tuple[torch.Tensor, torch.Tensor] | None = None) -> torch.Tensor:
        """(R,) for data rows `rows`: the largest (below cfg.decrease_quantile 1, that
        quantile), over the sampled actions u (cfg.decrease_actions - 1 uniform ones and
        the stop action; the stop action alone under the "stop" target), of the smallest
        B(f(x, u), h') over the row's scene (`decrease_scene`, or `scene` as it returned),
        f the learned dynamics, scored in (a jitter of) the frame of x, where h' was
        observed; without gradient for the backup form (LossConfig.decrease_backup)."""
        d, robot = self.data, self.robot
        x = d.x[rows]
        C = len(rows)
        K = 1 if self.cfg.decrease_target == "stop" else self.cfg.decrease_actions
        hist = (scene if scene is not None else self.decrease_scene(rows))[1]
        stop = torch.as_tensor(np.stack([robot.stop_action(xi) for xi in x.numpy()]),
                               dtype=torch.float32) if C else torch.zeros(0, len(robot.action_low))
        acts = torch.cat([uniform_actions(robot, (C, K - 1), self.gen), stop[:, None]], dim=1)
        with torch.no_grad():
            nxt = self.dynamics.predict(x[:, None].expand(C, K, x.shape[1]).reshape(C * K, -1),
                                        acts.reshape(C * K, -1)).reshape(C, K, -1)
        ref = jittered_ref(x, self.cfg.ref_jitter, self.gen)
        with torch.set_grad_enabled(torch.is_grad_enabled() and not self.loss.decrease_backup):
            b = pairwise_barrier(self.model, nxt, hist, ref).min(dim=2).values  # (C, K)
            q = self.cfg.decrease_quantile
            return b.max(dim=1).values if q == 1 else torch.quantile(b, q, dim=1)

    def snapshot(self) -> dict:
        return {"model": copy.deepcopy(self.model.state_dict()),
                "opt": copy.deepcopy(self.opt.state_dict()), "history": list(self.history),
                "refine_log": list(self.refine_log), "gen": self.gen.get_state()}

    def restore(self, snap: dict) -> None:
        self.model.load_state_dict(snap["model"])
        self.opt.load_state_dict(snap["opt"])
        self.history, self.refine_log = list(snap["history"]), list(snap["refine_log"])
        self.gen.set_state(snap["gen"])


@torch.no_grad()
def quality(model: SNCBF, d: PairData, loss: LossConfig, dt: float) -> dict:
    """Accuracy on safe and unsafe pairs and the CBF-violation fraction on transitions."""
    b = model(_f32(d.x), _f32(d.h)).numpy()
    b2 = model(_f32(d.x2), _f32(d.h2)).numpy()
    safe = ~d.unsafe
    viol = (b2 - b) / dt + loss.kappa * b < 0
    return {"pairs": len(d), "safe_accuracy": float(np.mean(b[safe] > 0)) if safe.any() else None,
            "unsafe_accuracy": float(np.mean(b[d.unsafe] <= 0)) if d.unsafe.any() else None,
            "cbf_violation_fraction": float(np.mean(viol[safe])) if safe.any() else None}
