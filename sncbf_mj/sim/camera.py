"""Offscreen frames of a MuJoCo scene: a camera that follows the robot or frames the room.

    camera = SceneCamera(model, width=640, height=480, view="follow")
    frame = camera.render(data, robot_xy, goal, trail)   # (H, W, 3) uint8
    camera.close()

Shadows and reflections are off, which makes CPU (llvmpipe) frames about 4x faster.
Extra drawings (a path, barrier level sets) come in through `overlays`: callables that
take the `mujoco.MjvScene` and add geoms with `add_polyline`/`add_marker`.
"""
from __future__ import annotations

import os
from typing import Callable

import mujoco
import numpy as np

from sncbf_mj.common import gl
from sncbf_mj.common.gl import INSTALL_HINT, RenderingUnavailable

Overlay = Callable[[mujoco.MjvScene], None]
PATH_RGBA = np.array([0.1, 0.6, 0.1, 1.0], dtype=np.float32)
GOAL_RGBA = np.array([0.95, 0.8, 0.1, 0.8], dtype=np.float32)
VIEWS = ("follow", "room")


def open_renderer(model: mujoco.MjModel, width: int, height: int,
                  max_geom: int = 20000) -> mujoco.Renderer:
    """A Renderer, or RenderingUnavailable naming the system packages to install."""
    if gl.problem is not None:
        raise RenderingUnavailable(gl.problem)
    try:
        return mujoco.Renderer(model, height=height, width=width, max_geom=max_geom)
    except ValueError:
        raise  # a size larger than <global offwidth/offheight>: mujoco's message says the fix
    except Exception as exc:  # GL loader errors come as several exception types
        backend = os.environ.get("MUJOCO_GL", "<unset>")
        raise RenderingUnavailable(
            f"could not create an offscreen GL context with MUJOCO_GL={backend}: {exc}. "
            + INSTALL_HINT) from exc


def add_polyline(scene: mujoco.MjvScene, points: np.ndarray, rgba: np.ndarray,
                 width: float = 3.0, z: float = 0.03) -> None:
    """Draw a ground polyline through (n, 2) points [m] as line segments `width` pixels
    wide (lines cost far less to render on a CPU than capsules)."""
    pts = np.asarray(points, dtype=np.float64)
    for a, b in zip(pts[:-1], pts[1:]):
        if scene.ngeom >= scene.maxgeom:
            return
        if np.allclose(a, b):
            continue
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_LINE, np.zeros(3), np.zeros(3),
                            np.eye(3).ravel(), rgba.astype(np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_LINE, width,
                             np.array([a[0], a[1], z]), np.array([b[0], b[1], z]))
        scene.ngeom += 1


def add_marker(scene: mujoco.MjvScene, xy: np.ndarray, radius: float, rgba: np.ndarray,
               height: float = 0.02) -> None:
    """Draw a flat disc at a ground point."""
    if scene.ngeom >= scene.maxgeom:
        return
    mujoco.mjv_initGeom(scene.geoms[scene.ngeom], mujoco.mjtGeom.mjGEOM_CYLINDER,
                        np.array([radius, height, 0.0]), np.array([xy[0], xy[1], height]),
                        np.eye(3).ravel(), rgba.astype(np.float32))
    scene.ngeom += 1


class SceneCamera:
    """One offscreen renderer and camera over a model.

    view "follow": a free camera `distance` metres from the robot, looking down at
    `elevation` degrees; "room": the scene's fixed `top` camera, which frames the floor.
    """

    def __init__(self, model: mujoco.MjModel, width: int = 640, height: int = 480,
                 distance: float = 10.0, elevation: float = -80.0, azimuth: float = 90.0,
                 view: str = "follow"):
        if view not in VIEWS:
            raise ValueError(f"view must be one of {VIEWS}, got {view!r}")
        self.view = view
        self._renderer = open_renderer(model, width, height)
        self._camera = mujoco.MjvCamera()
        if view == "room":
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FIXED
            self._camera.fixedcamid = model.camera("top").id
        else:
            self._camera.type = mujoco.mjtCamera.mjCAMERA_FREE
        self._camera.distance = distance
        self._camera.elevation = elevation
        self._camera.azimuth = azimuth
        self._option = mujoco.MjvOption()

    def render(self, data: mujoco.MjData, robot_xy: np.ndarray, goal: np.ndarray | None = None,
               trail: np.ndarray | None = None, overlays: tuple[Overlay, ...] = ()) -> np.ndarray:
        """One frame (H, W, 3) uint8: the scene, the robot's (n, 2) trail [m], the goal
        disc and the overlays."""
        if self.view == "follow":
            self._camera.lookat[:] = (robot_xy[0], robot_xy[1], 0.0)
        r = self._renderer
        r.update_scene(data, camera=self._camera, scene_option=self._option)
        scene = r.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        if trail is not None:
            add_polyline(scene, trail, PATH_RGBA)
        if goal is not None:
            add_marker(scene, goal, 0.25, GOAL_RGBA)
        for overlay in overlays:
            overlay(scene)
        return r.render().copy()

    def close(self) -> None:
        self._renderer.close()
