"""evaluation.empty_sets: at an empty feasible set, whether each obstacle alone admits an
action (a composition failure) or some obstacle alone admits none."""
import numpy as np
import pytest
import torch

from conftest import DistanceBarrier, barrier_training
from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.controllers.barrier_filter import BarrierFilter, FilterConfig
from sncbf_mj.evaluation.empty_sets import empty_set_anatomy
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.robots.registry import make_robot
from sncbf_mj.scenarios.base import Observation


def standing(*xs: float) -> np.ndarray:
    """(N, 8, 4) histories of pedestrians standing at (x, 0)."""
    return np.stack([np.tile([x, 0.0, 0.0, 0.0], (8, 1)) for x in xs])


@pytest.fixture(scope="module")
def car_filter():
    robot = make_robot("car")
    dynamics = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")[0]
    return BarrierFilter(robot, dynamics, DistanceBarrier(7, 8, barrier_training()),
                         FilterConfig(), control_dt=0.1)


def anatomy(car_filter, *xs):
    obs = Observation(ego=np.zeros(7), goal=np.array([3.0, 0.0]), obstacles_world=standing(*xs))
    return empty_set_anatomy(car_filter, obs, torch.Generator().manual_seed(0), actions=1024)


def test_two_pedestrians_each_escapable_alone_but_not_together_are_a_composition_failure(car_filter):
    # at rest, 0.995 m from each: driving on escapes the one behind, reversing the one ahead
    a = anatomy(car_filter, 0.995, -0.995)
    assert a["sensed"] == 2 and a["nearest_m"] == pytest.approx(0.995)
    assert min(a["best_each"]) > 0 and a["best_common"] <= 0
    assert a["kind"] == "composition"


def test_one_pedestrian_too_close_to_escape_alone_is_a_single_failure(car_filter):
    a = anatomy(car_filter, 0.8, -2.5)  # no action gains 0.2 m in one period from rest
    assert a["best_each"][0] <= 0 < a["best_each"][1]
    assert a["kind"] == "single"


def test_a_set_that_is_not_empty_has_no_kind(car_filter):
    a = anatomy(car_filter, 1.5, -1.5)
    assert a["best_common"] > 0 and a["kind"] is None
    none = anatomy(car_filter, 5.0)  # beyond the 3 m sensing radius
    assert none["sensed"] == 0 and none["kind"] is None
