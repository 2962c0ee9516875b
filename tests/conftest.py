import numpy as np
import pytest
import torch

import sncbf_mj  # noqa: F401  (GL backend before mujoco)
from sncbf_mj.models.barrier import SNCBF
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


class DistanceBarrier(SNCBF):
    """An analytic SN-CBF: B = the distance [m] from the ego's root to the obstacle's last
    position, less 1 m."""

    def encode_ego(self, x, ref=None):
        return x[..., :2]

    def encode_history(self, h, ref=None):
        return -h[..., -1, :2]

    def head_from(self, ego_code, hist_code):
        return torch.linalg.norm(ego_code + hist_code, dim=-1) - 1.0


def barrier_training():
    """How the tests' barriers count as trained: γ 0.1, sensing radius 3 m."""
    from sncbf_mj.models.barrier import BarrierTraining
    return BarrierTraining(gamma=0.1, sensing_radius=3.0)


@pytest.fixture(scope="session")
def tiny_ppo_car(tmp_path_factory):
    """A car PPO checkpoint after 64 steps: a real SB3 policy for plumbing tests."""
    from sncbf_mj.training.ppo import PPOHyper, PPOTrainingConfig, save_ppo, train_ppo
    cfg = PPOTrainingConfig(robot="car", arena="room", pedestrians=2, timesteps=128,
                            warmup_timesteps=64, envs=1,
                            subprocess=False, hyper=PPOHyper(n_steps=64, batch_size=32))  # both phases
    model, report = train_ppo(cfg)
    return str(save_ppo(tmp_path_factory.mktemp("ppo") / "ppo_car.zip", model, cfg, report))
