"""sncbf_mj: Sequential Neural Control Barrier Functions, as a MuJoCo physics study.

Importing the package chooses an offscreen GL backend (EGL, else OSMesa) unless
MUJOCO_GL is set; this must happen before `mujoco` is first imported.
"""
from sncbf_mj.common.gl import choose_backend as _choose_backend

_choose_backend()

__version__ = "0.1.0"


def _register_gym_env() -> None:
    """gymnasium.make("sncbf_mj/Navigation-v0", ...) works once sncbf_mj is imported."""
    try:
        import gymnasium
    except ImportError:  # the RL adapter is optional
        return
    if "sncbf_mj/Navigation-v0" not in gymnasium.registry:
        gymnasium.register(id="sncbf_mj/Navigation-v0",
                           entry_point="sncbf_mj.scenarios.gym_env:GymNavigationEnv")


_register_gym_env()
