"""A user's controller for `python -m experiments.suite`: a sampling MPC that predicts
pedestrians at constant velocity.

    python -m experiments.suite --controller examples.cv_mpc:make --quick

Each decision it samples `candidates` actions, holds each for `horizon` control periods
through the robot's learned dynamics (checkpoints/dynamics_<robot>.pt: model-free), moves
every observed pedestrian along its last velocity, and picks the action whose end is
nearest the goal among those that keep `clearance` metres from every predicted pedestrian
(the one that keeps farthest from them when none does).
"""
from __future__ import annotations

import numpy as np
import torch

from sncbf_mj.common.paths import CHECKPOINTS
from sncbf_mj.controllers.base import Decision, resolve_dynamics


class ConstantVelocityMPC:
    def __init__(self, scenario, generator, candidates, horizon, clearance):
        robot, dt = scenario.robot, scenario.config.control_dt
        name = "holonomic" if robot.name == "holonomic" else robot.name
        self.dynamics = resolve_dynamics(str(CHECKPOINTS / f"dynamics_{name}.pt"), robot, dt)
        self.robot, self.dt, self.generator = robot, dt, generator
        self.candidates, self.horizon = candidates, horizon
        self.reach = clearance + robot.radius + scenario.obstacle_radius()
        self.low = torch.as_tensor(robot.action_low, dtype=torch.float32)
        self.high = torch.as_tensor(robot.action_high, dtype=torch.float32)

    def reset(self, state):
        pass

    @torch.no_grad()
    def decide(self, obs) -> Decision:
        u = self.low + (self.high - self.low) * torch.rand(
            self.candidates, len(self.low), generator=self.generator)
        x = torch.as_tensor(obs.ego, dtype=torch.float32).expand(self.candidates, -1)
        peds = torch.as_tensor(obs.obstacles_world[:, -1], dtype=torch.float32)  # (N, 4)
        gap = torch.full((self.candidates,), float("inf"))
        for k in range(1, self.horizon + 1):
            x = self.dynamics.predict(x, u)
            if len(peds):
                future = peds[:, :2] + k * self.dt * peds[:, 2:]
                d = torch.cdist(x[:, :2], future).min(dim=1).values
                gap = torch.minimum(gap, d)
        goal = torch.as_tensor(obs.goal, dtype=torch.float32)
        cost = torch.linalg.norm(x[:, :2] - goal, dim=1)
        safe = gap > self.reach
        best = int(torch.argmin(torch.where(safe, cost, torch.inf))) if safe.any() \
            else int(torch.argmax(gap))
        # not a filter: it always acts (feasible=True), the count is its safe candidates
        return Decision(u[best].numpy().astype(np.float64), True, int(safe.sum()),
                        float("nan"))


def make(scenario, *, generator, candidates: int = 128, horizon: int = 10,
         clearance: float = 0.1) -> ConstantVelocityMPC:
    """factory(scenario, *, generator, **settings) -> Controller, as the registry's are."""
    return ConstantVelocityMPC(scenario, generator, candidates, horizon, clearance)
