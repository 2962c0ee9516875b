"""Pick an offscreen GL backend before mujoco is imported.

MuJoCo reads MUJOCO_GL once, when `mujoco` is first imported. `sncbf_mj/__init__.py`
calls `choose_backend()` so that, unless the user set MUJOCO_GL, EGL is used where its
libraries load and OSMesa is the fallback. This module must not import mujoco.
"""
from __future__ import annotations

import ctypes
import ctypes.util
import os

EGL_PACKAGES = "libegl1 libopengl0 libgl1-mesa-dri"
OSMESA_PACKAGES = "libosmesa6"
VALID_BACKENDS = ("egl", "osmesa", "glfw", "glx")

problem: str | None = None
"""Why rendering cannot work in this process (a MUJOCO_GL that names no usable backend),
or None; render.video raises RenderingUnavailable with it when a renderer is opened."""


class RenderingUnavailable(RuntimeError):
    """No offscreen GL context could be made."""


INSTALL_HINT = (
    "Offscreen rendering needs EGL (Debian/Ubuntu: `apt-get install "
    f"{EGL_PACKAGES}`) or OSMesa (`apt-get install {OSMESA_PACKAGES}` and "
    "MUJOCO_GL=osmesa). `bash scripts/bootstrap.sh` installs the EGL packages.")


def _loads(*names: str) -> bool:
    for name in names:
        try:
            ctypes.CDLL(name)
            return True
        except OSError:
            path = ctypes.util.find_library(name.removeprefix("lib").split(".so")[0])
            if path:
                try:
                    ctypes.CDLL(path)
                    return True
                except OSError:
                    pass
    return False


def egl_available() -> bool:
    return _loads("libEGL.so.1") and _loads("libOpenGL.so.0")


def osmesa_available() -> bool:
    return _loads("libOSMesa.so.8", "libOSMesa.so.6", "libOSMesa.so")


def choose_backend() -> str | None:
    """Set MUJOCO_GL to 'egl' or 'osmesa' unless already set; returns the choice.

    With neither available, MUJOCO_GL stays unset (mujoco then imports with GLFW, which
    simulates fine and fails only when a renderer is opened, with INSTALL_HINT).
    A MUJOCO_GL that is no backend name, or names one whose libraries are missing, would
    make `import mujoco` itself fail, although simulation needs no GL. So it is replaced
    by 'disable' (mujoco imports without GL), `problem` says why, and only opening a
    renderer fails, with that message.
    """
    global problem
    chosen = os.environ.get("MUJOCO_GL")
    if chosen is not None:
        name = chosen.lower().strip()
        if name in ("disable", "disabled", "off", "false", "0"):
            problem = f"MUJOCO_GL={chosen} disables rendering; unset it to let sncbf_mj pick a backend"
            return chosen
        check = {"egl": egl_available, "osmesa": osmesa_available}.get(name)
        if name not in VALID_BACKENDS:
            problem = (f"MUJOCO_GL={chosen!r} is not a rendering backend; use one of "
                       f"{VALID_BACKENDS} or unset it to let sncbf_mj pick one")
        elif check is not None and not check():
            problem = (f"MUJOCO_GL={chosen} but its libraries do not load. " + INSTALL_HINT
                       + " Or unset MUJOCO_GL to let sncbf_mj pick a backend.")
        if problem is not None:
            os.environ["MUJOCO_GL"] = "disable"
            return None
        return chosen
    if egl_available():
        os.environ["MUJOCO_GL"] = "egl"
    elif osmesa_available():
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")
    else:
        return None  # rendering will fail with INSTALL_HINT; simulation still works
    if os.environ["MUJOCO_GL"] == "egl":
        os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    return os.environ["MUJOCO_GL"]
