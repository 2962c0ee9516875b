"""Offscreen video of an episode: a camera that follows the robot, its path and goal.

One `mujoco.Renderer` is opened per video and closed at the end; shadows and
reflections are off, which makes CPU (llvmpipe) frames about 4x faster.
Extra drawings (e.g. barrier level sets) come in through `overlays`: callables that
take the `mujoco.MjvScene` and add geoms with `add_polyline`/`add_marker`.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Callable

import imageio.v2 as imageio
import mujoco
import numpy as np

from sncbf_mj.common import gl
from sncbf_mj.common.io import check_writable_dir
from sncbf_mj.common.gl import INSTALL_HINT, RenderingUnavailable

Overlay = Callable[[mujoco.MjvScene], None]
PATH_RGBA = np.array([0.1, 0.6, 0.1, 1.0], dtype=np.float32)
GOAL_RGBA = np.array([0.95, 0.8, 0.1, 0.8], dtype=np.float32)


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


def write_mp4(path: str | Path, frames: list[np.ndarray], fps: float) -> Path:
    """Write frames (H, W, 3) uint8 as an mp4, atomically (a temporary name, renamed);
    nothing partial is left behind on failure."""
    path = Path(path)
    if not frames:
        raise RuntimeError("no frames were captured")
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.stem + ".partial.mp4")
    try:
        with imageio.get_writer(tmp, fps=fps, codec="libx264", quality=7,
                                macro_block_size=8) as writer:
            for frame in frames:
                writer.append_data(frame)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


def draw_text(frame: np.ndarray, lines: list[str]) -> np.ndarray:
    """Write lines of text in the top-left corner of a frame (in place, white on a dark band)."""
    from PIL import Image, ImageDraw
    img = Image.fromarray(frame)
    draw = ImageDraw.Draw(img)
    h = 14 * len(lines) + 8
    draw.rectangle([0, 0, 8 + 7 * max(map(len, lines)), h], fill=(20, 20, 20))
    for i, line in enumerate(lines):
        draw.text((6, 4 + 14 * i), line, fill=(255, 255, 255))
    frame[:] = np.asarray(img)
    return frame


class EpisodeVideo:
    """Collects frames of one episode and writes an mp4.

    Usage: `video = EpisodeVideo(model, path)`, then `video.capture(data, robot_xy, goal)`
    after each control step, then `video.close()`. view "follow": a camera that follows
    the robot; "room": the scene's fixed `top` camera, which frames the whole floor.
    """

    def __init__(self, model: mujoco.MjModel, path: str | Path, width: int = 640,
                 height: int = 480, fps: float = 10.0, distance: float = 10.0,
                 elevation: float = -80.0, azimuth: float = 90.0, view: str = "follow"):
        if view not in ("follow", "room"):
            raise ValueError(f"view must be 'follow' or 'room', got {view!r}")
        self.path = Path(path)
        check_writable_dir(self.path.parent, "video path")
        self.fps, self.view = fps, view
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
        self._trail: list[np.ndarray] = []
        self._frames: list[np.ndarray] = []

    def capture(self, data: mujoco.MjData, robot_xy: np.ndarray, goal: np.ndarray,
                overlays: tuple[Overlay, ...] = (), text: list[str] | None = None) -> np.ndarray:
        """Render one frame (H, W, 3) uint8, with the path, the goal, overlays and text."""
        xy = np.asarray(robot_xy, dtype=float)[:2].copy()
        # keep trail points >= 10 cm apart so drawing cost stays bounded
        if not self._trail or np.linalg.norm(xy - self._trail[-1]) >= 0.1:
            self._trail.append(xy)
        if self.view == "follow":
            self._camera.lookat[:] = (robot_xy[0], robot_xy[1], 0.0)
        r = self._renderer
        r.update_scene(data, camera=self._camera, scene_option=self._option)
        scene = r.scene
        scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = False
        scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = False
        add_polyline(scene, np.array(self._trail + [xy]), PATH_RGBA)
        add_marker(scene, goal, 0.25, GOAL_RGBA)
        for overlay in overlays:
            overlay(scene)
        frame = r.render().copy()
        if text:
            draw_text(frame, text)
        self._frames.append(frame)
        return frame

    @property
    def frames(self) -> list[np.ndarray]:
        return self._frames

    def close(self, write: bool = True) -> Path:
        """Free GL and (write) the mp4, atomically."""
        self._renderer.close()
        if write:
            write_mp4(self.path, self._frames, self.fps)
        return self.path


def side_by_side(path: str | Path, left: list[np.ndarray], right: list[np.ndarray],
                 fps: float) -> Path:
    """Two episodes' frames next to each other; the shorter holds its last frame."""
    n = max(len(left), len(right))
    pad = lambda f: f + [f[-1]] * (n - len(f))
    gap = np.full((left[0].shape[0], 8, 3), 255, dtype=np.uint8)
    return write_mp4(path, [np.hstack([a, gap, b]) for a, b in zip(pad(left), pad(right))], fps)
