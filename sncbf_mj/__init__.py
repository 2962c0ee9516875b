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
        # 25 s of 0.1 s control periods: the default ("crossing") arena's time limit;
        # the env raises if a spec's limit is shorter than its scenario's
        gymnasium.register(id="sncbf_mj/Navigation-v0",
                           entry_point="sncbf_mj.scenarios.gym_env:GymNavigationEnv",
                           max_episode_steps=250)


_register_gym_env()
