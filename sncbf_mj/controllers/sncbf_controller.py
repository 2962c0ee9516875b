"""The SN-CBF sampling controller (paper Sec. VI).

Every control step:
  1. candidates: l actions, uniform over the action box, always including the previous
     action and the stop action;
  2. the learned dynamics predict each candidate's next state x'_i (one batch);
  3. the aggregated barrier prod_j max(min(B(x'_i, h_j), b) / b, 0) over pedestrians
     within `sensing_radius` scores every (candidate, pedestrian) pair in one pass: each
     pedestrian's history is encoded once (in the frame of the current pose), each
     candidate once, and the head's factored first layer broadcasts the two;
  4. feasible candidates have aggregated B > 0; the one whose predicted position is
     nearest the goal is applied. With none feasible the robot brakes (stop action) and
     the step is a control failure.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from sncbf_mj.dynamics.model import DynamicsModel
from sncbf_mj.envs.navigation import Observation
from sncbf_mj.robots.base import Robot
from sncbf_mj.sncbf.aggregate import aggregate
from sncbf_mj.sncbf.model import SNCBF


@dataclass(frozen=True)
class SNCBFControllerConfig:
    candidates: int = 128
    """l: actions scored per step, previous and stop action included."""
    sensing_radius: float = 3.0
    """[m] pedestrians farther than this count as factor 1."""
    b_clip: float = 0.1
    """b: barrier values at or above it count as fully safe (the training margin gamma)."""


def sample_candidates(robot: Robot, n: int, previous: np.ndarray, state: np.ndarray,
                      gen: torch.Generator) -> torch.Tensor:
    """(n, m) float32: n - 2 uniform actions, then the previous action, then the stop action."""
    lo = torch.as_tensor(robot.action_low, dtype=torch.float32)
    hi = torch.as_tensor(robot.action_high, dtype=torch.float32)
    rand = lo + (hi - lo) * torch.rand(n - 2, len(lo), generator=gen)
    fixed = torch.as_tensor(np.stack([previous, robot.stop_action(state)]), dtype=torch.float32)
    return torch.cat([rand, fixed])


def to_action(robot: Robot, candidate: torch.Tensor) -> np.ndarray:
    """A float32 candidate as a float64 action; float32 sampling can round a hair past
    the bounds, so this clips by at most that rounding."""
    return np.clip(candidate.double().numpy(), robot.action_low, robot.action_high)


@dataclass
class Decision:
    action: np.ndarray
    feasible: bool
    """False: no candidate was feasible, the robot brakes and the step is a failure."""
    n_feasible: int
    barrier: float
    """Aggregated barrier of the chosen candidate's predicted next state."""


class SNCBFController:
    def __init__(self, robot: Robot, dynamics: DynamicsModel, barrier: SNCBF,
                 config: SNCBFControllerConfig = SNCBFControllerConfig(),
                 generator: torch.Generator | None = None):
        if config.candidates < 3:
            raise ValueError("candidates must be >= 3 (random ones + previous + stop)")
        self.robot, self.dynamics, self.barrier, self.config = robot, dynamics, barrier, config
        self.gen = generator if generator is not None else torch.Generator().manual_seed(0)
        self.previous = np.asarray(robot.stop_action(np.zeros(robot.state_dim)), dtype=float)

    def reset(self, state: np.ndarray) -> None:
        self.previous = self.robot.stop_action(state)

    def candidates(self, state: np.ndarray) -> torch.Tensor:
        return sample_candidates(self.robot, self.config.candidates, self.previous, state, self.gen)

    @torch.no_grad()
    def scores(self, state: np.ndarray, histories: np.ndarray, actions: torch.Tensor):
        """(next states (l, n), aggregated barrier (l,)) for candidate actions."""
        x = torch.as_tensor(state, dtype=torch.float32)
        nxt = self.dynamics.predict(x, actions)
        last = histories[:, -1, :2]
        near = np.sum((last - state[:2]) ** 2, axis=1) <= self.config.sensing_radius ** 2
        if not near.any():
            return nxt, torch.ones(len(actions))
        ref = x[:3].expand(len(actions), 3)
        ego = self.barrier.encode_ego(nxt, ref)  # (l, H): once per action
        h = torch.as_tensor(histories[near], dtype=torch.float32)
        hist = self.barrier.encode_history(h, x[:3].expand(len(h), 3))  # (P, H): once per pedestrian
        b = self.barrier.head_from(ego[:, None], hist[None])  # (l, P)
        return nxt, aggregate(b, self.config.b_clip)

    def decide(self, obs: Observation) -> Decision:
        state = obs.ego
        actions = self.candidates(state)
        nxt, agg = self.scores(state, obs.pedestrians_world, actions)
        feasible = agg > 0
        if not feasible.any():
            action = self.robot.stop_action(state)
            self.previous = action
            return Decision(action, False, 0, 0.0)
        dist = torch.linalg.norm(nxt[:, :2] - torch.as_tensor(obs.goal, dtype=torch.float32), dim=1)
        dist[~feasible] = torch.inf
        i = int(torch.argmin(dist))
        action = to_action(self.robot, actions[i])
        self.previous = action
        return Decision(action, True, int(feasible.sum()), float(agg[i]))
