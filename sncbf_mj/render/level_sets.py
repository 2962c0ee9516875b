"""Level sets of the aggregated SN-CBF around the robot, drawn into a MuJoCo scene.

The field is `sncbf_mj.models.landscape.landscape`: the aggregated barrier at robot positions
on a grid around the robot, with the robot's current heading and velocity.
"""
from __future__ import annotations

import contourpy
import mujoco
import numpy as np

from sncbf_mj.controllers.sncbf import SNCBFController
from sncbf_mj.models.landscape import landscape
from sncbf_mj.render.video import add_polyline
from sncbf_mj.scenarios.base import Observation

LEVELS = (1e-3, 0.5, 0.95)
"""Drawn levels: the zero level set (unsafe inside), the middle, nearly fully safe."""
LEVEL_RGBA = (np.array([0.9, 0.1, 0.1, 1.0], dtype=np.float32),
              np.array([0.95, 0.55, 0.1, 1.0], dtype=np.float32),
              np.array([0.2, 0.6, 0.95, 1.0], dtype=np.float32))


def level_set_overlay(ctrl: SNCBFController, obs: Observation, half: float = 3.0, n: int = 31):
    """A video overlay drawing the LEVELS of the aggregated barrier on the floor."""
    xs, ys, val = landscape(ctrl.barrier, obs.ego, obs.obstacles_world, half, n)
    gen = contourpy.contour_generator(xs, ys, val)
    lines = [gen.lines(level) for level in LEVELS]

    def draw(scene: mujoco.MjvScene) -> None:
        for segs, rgba in zip(lines, LEVEL_RGBA):
            for seg in segs:
                add_polyline(scene, seg, rgba, width=2.0, z=0.02)

    return draw
