"""Offscreen video of an episode: a camera that follows the robot, its path and goal.

One `sim.camera.SceneCamera` (shadows and reflections off) is opened per video and
closed at the end. Extra drawings (e.g. barrier level sets) come in through `overlays`:
callables that take the `mujoco.MjvScene` and add geoms with `add_polyline`/`add_marker`.
"""
from __future__ import annotations

import os
from pathlib import Path

import imageio.v2 as imageio
import mujoco
import numpy as np

from sncbf_mj.common.io import check_writable_dir
from sncbf_mj.sim.camera import (GOAL_RGBA, PATH_RGBA, Overlay, SceneCamera,  # noqa: F401
                                 add_marker, add_polyline, open_renderer)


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
        self.path = Path(path)
        check_writable_dir(self.path.parent, "video path")
        self.fps, self.view = fps, view
        self._camera = SceneCamera(model, width, height, distance, elevation, azimuth, view)
        self._trail: list[np.ndarray] = []
        self._frames: list[np.ndarray] = []

    def capture(self, data: mujoco.MjData, robot_xy: np.ndarray, goal: np.ndarray,
                overlays: tuple[Overlay, ...] = (), text: list[str] | None = None) -> np.ndarray:
        """Render one frame (H, W, 3) uint8, with the path, the goal, overlays and text."""
        xy = np.asarray(robot_xy, dtype=float)[:2].copy()
        # keep trail points >= 10 cm apart so drawing cost stays bounded
        if not self._trail or np.linalg.norm(xy - self._trail[-1]) >= 0.1:
            self._trail.append(xy)
        frame = self._camera.render(data, xy, goal, np.array(self._trail + [xy]), overlays)
        if text:
            draw_text(frame, text)
        self._frames.append(frame)
        return frame

    @property
    def frames(self) -> list[np.ndarray]:
        return self._frames

    def close(self, write: bool = True) -> Path:
        """Free GL and (write) the mp4, atomically."""
        self._camera.close()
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
