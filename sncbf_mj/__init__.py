"""sncbf_mj: Sequential Neural Control Barrier Functions, as a MuJoCo physics study.

Importing the package chooses an offscreen GL backend (EGL, else OSMesa) unless
MUJOCO_GL is set; this must happen before `mujoco` is first imported.
"""
from sncbf_mj.common.gl import choose_backend as _choose_backend

_choose_backend()

__version__ = "0.1.0"
