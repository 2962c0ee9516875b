"""Level sets of the aggregated SN-CBF around the robot, drawn into a MuJoCo scene.

The field is the aggregated barrier at robot positions on a grid around the robot,
with the robot's current heading and velocity, scored exactly as the controller
scores candidates (frame of the current pose; each history encoded once).
"""
from __future__ import annotations

import contourpy
import mujoco
import numpy as np
import torch

from sncbf_mj.controllers.sncbf_controller import SNCBFController
from sncbf_mj.envs.navigation import Observation
from sncbf_mj.render.video import add_polyline

LEVELS = (1e-3, 0.5, 0.95)
"""Drawn levels: the zero level set (unsafe inside), the middle, nearly fully safe."""
LEVEL_RGBA = (np.array([0.9, 0.1, 0.1, 1.0], dtype=np.float32),
              np.array([0.95, 0.55, 0.1, 1.0], dtype=np.float32),
              np.array([0.2, 0.6, 0.95, 1.0], dtype=np.float32))


@torch.no_grad()
def barrier_field(ctrl: SNCBFController, obs: Observation, half: float = 3.0,
                  n: int = 49) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Grid xs (n,), ys (n,) and aggregated barrier values (n, n) [row = y]."""
    x0 = obs.ego
    xs = x0[0] + np.linspace(-half, half, n)
    ys = x0[1] + np.linspace(-half, half, n)
    gx, gy = np.meshgrid(xs, ys)
    states = np.repeat(x0[None], n * n, 0)
    states[:, 0], states[:, 1] = gx.ravel(), gy.ravel()
    from sncbf_mj.sncbf.aggregate import aggregate
    hist = obs.pedestrians_world
    near = np.sum((hist[:, -1, :2] - x0[:2]) ** 2, 1) <= (ctrl.config.sensing_radius + half) ** 2
    if not near.any():
        return xs, ys, np.ones((n, n))
    model = ctrl.barrier
    ref = torch.as_tensor(x0[:3], dtype=torch.float32)
    s = torch.as_tensor(states, dtype=torch.float32)
    ego = model.encode_ego(s, ref.expand(len(s), 3))
    h = torch.as_tensor(hist[near], dtype=torch.float32)
    code = model.encode_history(h, ref.expand(len(h), 3))
    b = model.head_from(ego[:, None], code[None])
    return xs, ys, aggregate(b, ctrl.config.b_clip).reshape(n, n).numpy()


def level_set_overlay(ctrl: SNCBFController, obs: Observation):
    """A video overlay drawing the LEVELS of the aggregated barrier on the floor."""
    xs, ys, val = barrier_field(ctrl, obs)
    gen = contourpy.contour_generator(xs, ys, val)
    lines = [gen.lines(level) for level in LEVELS]

    def draw(scene: mujoco.MjvScene) -> None:
        for segs, rgba in zip(lines, LEVEL_RGBA):
            for seg in segs:
                add_polyline(scene, seg, rgba, width=0.02, z=0.02)

    return draw
