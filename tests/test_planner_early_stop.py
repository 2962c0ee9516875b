"""Goal-approach plans end early only where no later period could change the choice:
the deployed composition chooses the same action with and without the early end."""
import dataclasses

import numpy as np
import torch

from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.controllers import anticipation
from sncbf_mj.controllers.compositions import DEPLOYED
from sncbf_mj.controllers.planner import CostPlanner
from sncbf_mj.controllers.sncbf import SNCBFController
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.models.ensemble import load_barrier
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

CKPT = REPO_DIR / "checkpoints"


def near_goal_observations(n: int = 20):
    """Observations of a car driving among 6 pedestrians, each with the goal moved to
    within 1.4 m of the car, ahead, beside or behind it (where the plans run)."""
    env = NavigationEnv(NavConfig(robot="car", n_pedestrians=6, arena_half_size=4.0, history_len=8))
    rng = np.random.default_rng(0)
    obs, out = env.reset(seed=5), []
    while len(out) < n:
        speed = rng.uniform(-0.5, 1.0)
        obs, info = env.step([speed, rng.uniform(-0.3, 0.3)])
        if info.collision or info.timeout or info.goal_reached:
            obs = env.reset(seed=5 + len(out))
            continue
        angle, dist = rng.uniform(-np.pi, np.pi), rng.uniform(0.2, 1.4)
        goal = obs.ego[:2] + dist * np.array([np.cos(obs.ego[2] + angle), np.sin(obs.ego[2] + angle)])
        out.append(dataclasses.replace(obs, goal=goal))
    return env, out


def test_the_early_end_chooses_as_the_full_length_plans_and_ends_early(monkeypatch):
    env, stream = near_goal_observations()
    dynamics = load_dynamics(CKPT / "dynamics_car.pt", robot="car")[0]
    barrier = load_barrier(str(CKPT / "sncbf_car_p2.pt"), robot="car")
    lengths = {False: [], True: []}
    plans = anticipation.approach_plans

    def recording(*args, **kwargs):
        out = plans(*args, **kwargs)
        lengths[CostPlanner.early_stop].append(out.shape[2])
        return out

    monkeypatch.setattr("sncbf_mj.controllers.planner.approach_plans", recording)
    chosen = {}
    for early in (False, True):
        monkeypatch.setattr(CostPlanner, "early_stop", early)
        ctrl = SNCBFController(env.robot, dynamics, barrier, DEPLOYED, torch.Generator().manual_seed(1),
                               control_dt=0.1, obstacle_radius=env.obstacle_radius())
        ctrl.reset(stream[0].ego)
        chosen[early] = [ctrl.decide(o).action for o in stream]
    full, early = lengths[False], lengths[True]
    assert len(full) == len(early) > 0.8 * len(stream) and set(full) == {25}
    assert np.array_equal(np.array(chosen[False]), np.array(chosen[True]))
    assert np.mean(early) < 20, f"the plans hardly ever ended early: {early}"
