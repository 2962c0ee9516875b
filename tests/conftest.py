import numpy as np
import pytest

import sncbf_mj  # noqa: F401  (GL backend before mujoco)
from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv


def standing_crowd(**kw) -> CrowdConfig:
    """Pedestrians with zero preferred speed: they stand still."""
    return CrowdConfig(speed_range=(0.0, 0.0), **kw)


@pytest.fixture
def make_env():
    def _make(n_pedestrians=0, **kw):
        return NavigationEnv(NavConfig(n_pedestrians=n_pedestrians, **kw))
    return _make


def place(env: NavigationEnv, start=(0.0, 0.0), yaw=0.0, goal=(4.0, 0.0), peds=(), seed=0):
    peds = np.asarray(peds, dtype=float).reshape(-1, 2)
    return env.reset_to(np.asarray(start, float), yaw, np.asarray(goal, float), peds,
                        np.random.default_rng(seed))


def barrier_training():
    """How the tests' barriers count as trained: γ 0.1, sensing radius 3 m."""
    from sncbf_mj.models.barrier import BarrierTraining
    return BarrierTraining(gamma=0.1, sensing_radius=3.0)
