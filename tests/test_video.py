"""Offscreen video: an mp4 that reads back with the right frames; clear GL errors."""
import os
import subprocess
import sys

import imageio.v2 as imageio
import pytest

from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.render.video import EpisodeVideo


def test_short_render_reads_back_with_expected_frames(tmp_path):
    env = NavigationEnv(NavConfig(n_pedestrians=4))
    obs = env.reset(seed=0)
    video = EpisodeVideo(env.model, tmp_path / "clip.mp4", width=160, height=120)
    for _ in range(12):
        obs, _ = env.step([1.5, 0.3])
        video.capture(env.data, obs.ego[:2], obs.goal)
    path = video.close()
    frames = imageio.mimread(path)
    assert len(frames) == 12
    assert frames[0].shape == (120, 160, 3)
    assert all(f.std() > 5 for f in frames), "frames are not blank"
    assert not list(tmp_path.glob("*.partial*")), "no temporary file is left behind"


def test_gymnasiums_record_video_writes_a_playable_file_of_the_robot_moving(tmp_path):
    import gymnasium
    import numpy as np
    import sncbf_mj  # noqa: F401  (registers the env)
    env = gymnasium.make("sncbf_mj/Navigation-v0", robot="single_integrator", n_pedestrians=3,
                         render_mode="rgb_array")
    env = gymnasium.wrappers.RecordVideo(env, str(tmp_path), episode_trigger=lambda e: True,
                                         name_prefix="nav")
    env.reset(seed=3)
    for _ in range(15):
        env.step(np.array([1.0, 0.0], dtype=np.float32))
    env.close()  # ends the recording
    (path,) = tmp_path.glob("nav-episode-0.mp4")
    frames = imageio.mimread(path)
    assert len(frames) == 16  # the reset frame and one per step
    assert frames[0].shape == (480, 480, 3) and all(f.std() > 5 for f in frames)
    # the camera follows the robot over a fixed floor: the picture changes as it moves
    assert np.abs(frames[-1].astype(int) - frames[0].astype(int)).mean() > 1.0


def test_missing_gl_names_the_packages_to_install():
    code = ("import sncbf_mj; from sncbf_mj.scenarios.navigation import NavigationEnv;"
            "from sncbf_mj.render.video import open_renderer;"
            "open_renderer(NavigationEnv().model, 32, 32)")
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    env["MUJOCO_GL"] = "glfw"  # what mujoco falls back to on a machine with no EGL/OSMesa
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert out.returncode != 0
    assert "RenderingUnavailable" in out.stderr and "libegl1 libopengl0 libgl1-mesa-dri" in out.stderr


def test_explicit_backend_with_missing_libraries_fails_only_rendering(monkeypatch):
    from sncbf_mj.common import gl
    monkeypatch.setenv("MUJOCO_GL", "osmesa")
    monkeypatch.setattr(gl, "osmesa_available", lambda: False)
    monkeypatch.setattr(gl, "problem", None)
    assert gl.choose_backend() is None
    assert "libosmesa6" in gl.problem and os.environ["MUJOCO_GL"] == "disable"


@pytest.mark.parametrize("value", ["foo", "Vulkan"])
def test_a_bad_mujoco_gl_leaves_simulation_working(value):
    code = ("import sncbf_mj\n"
            "from sncbf_mj.scenarios.navigation import NavigationEnv\n"
            "from sncbf_mj.render.video import open_renderer\n"
            "env = NavigationEnv(); env.reset(seed=0); env.step([1.0, 0.0]); print('simulated')\n"
            "open_renderer(env.model, 32, 32)")
    env = {**os.environ, "MUJOCO_GL": value}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    assert "simulated" in out.stdout, out.stderr
    assert out.returncode != 0 and "RenderingUnavailable" in out.stderr
    assert f"MUJOCO_GL={value}" in out.stderr or f"MUJOCO_GL={value!r}" in out.stderr
