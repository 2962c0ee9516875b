"""Fitting a DynamicsModel to rollouts: held-out split, early stopping, progress."""
from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
import torch
from tqdm import tqdm

from sncbf_mj.models.dynamics import DynamicsConfig, DynamicsModel
from sncbf_mj.training.rollouts import Rollouts


@dataclass(frozen=True)
class FitConfig:
    epochs: int = 200
    batch_size: int = 256
    lr: float = 2e-3
    weight_decay: float = 1e-5
    holdout: float = 0.2
    """Fraction of episodes held out for validation and the accuracy report."""
    patience: int = 20
    """Stop after this many epochs without a better validation loss."""
    seed: int = 0
    model: DynamicsConfig = DynamicsConfig()


def tensors(r: Rollouts) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    f = lambda a: torch.as_tensor(a, dtype=torch.float32)
    return f(r.state), f(r.action), f(r.next_state)


def fit(data: Rollouts, cfg: FitConfig, progress: bool = True):
    """Returns (model, history, train, held_out). history: list of per-epoch dicts."""
    rng = np.random.default_rng(cfg.seed)
    gen = torch.Generator().manual_seed(cfg.seed)
    torch.manual_seed(cfg.seed)  # nn.Linear initialisation draws from the default generator
    train, held = data.split_by_episode(cfg.holdout, rng)
    s, a, s2 = tensors(train)
    vs, va, vs2 = tensors(held)
    model = DynamicsModel(s.shape[1], a.shape[1], cfg.model)
    model.fit_normalisation(s, a, s2)
    y, vy = model.normalised_targets(s, s2), model.normalised_targets(vs, vs2)
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, cfg.epochs)
    best, best_state, since, history = np.inf, None, 0, []
    bar = tqdm(range(cfg.epochs), desc="fit dynamics", disable=not progress)
    for epoch in bar:
        model.train()
        perm = torch.randperm(len(s), generator=gen)
        total = 0.0
        for i in range(0, len(s), cfg.batch_size):
            idx = perm[i:i + cfg.batch_size]
            loss = torch.mean((model(s[idx], a[idx]) - y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            total += loss.item() * len(idx)
        sched.step()
        model.eval()
        with torch.no_grad():
            val = float(torch.mean((model(vs, va) - vy) ** 2))
        history.append({"epoch": epoch, "train_mse": total / len(s), "val_mse": val})
        bar.set_postfix(train=f"{total / len(s):.4f}", val=f"{val:.4f}")
        if val < best - 1e-6:
            best, best_state, since = val, copy.deepcopy(model.state_dict()), 0
        else:
            since += 1
            if since >= cfg.patience:
                break
    model.load_state_dict(best_state)
    model.eval()
    return model, history, train, held
