"""Learned dynamics: frame invariance, learning beats a baseline, checkpoints."""
import numpy as np
import pytest
import torch

from sncbf_mj.training.dynamics_accuracy import constant_velocity_position_error, open_loop_errors
from sncbf_mj.models.dynamics_checkpoint import CheckpointError, load_dynamics, save_dynamics
from sncbf_mj.models.dynamics import DynamicsConfig, DynamicsModel
from sncbf_mj.training.rollouts import RolloutConfig, Rollouts, collect
from sncbf_mj.training.dynamics_fit import FitConfig, fit


@pytest.fixture(scope="module")
def car_rollouts():
    return collect(RolloutConfig(robot="car", episodes=24, steps=60, seed=1), progress=False)


def random_model(state_dim=7, action_dim=2, seed=0):
    torch.manual_seed(seed)
    m = DynamicsModel(state_dim, action_dim, DynamicsConfig(hidden=32, layers=2))
    for p in m.net.parameters():
        torch.nn.init.normal_(p, std=0.3)
    return m.double()


def test_prediction_rotates_and_translates_with_the_state():
    model = random_model()
    rng = np.random.default_rng(0)
    state = torch.tensor(rng.normal(size=(16, 7)))
    action = torch.tensor(rng.normal(size=(16, 2)))
    theta, shift = 1.1, torch.tensor([3.0, -2.0])
    c, s = np.cos(theta), np.sin(theta)
    R = torch.tensor([[c, -s], [s, c]])
    moved = state.clone()
    moved[:, :2] = state[:, :2] @ R.T + shift
    moved[:, 2] = state[:, 2] + theta
    with torch.no_grad():
        p, q = model.predict(state, action), model.predict(moved, action)
    assert torch.allclose(q[:, :2], p[:, :2] @ R.T + shift, atol=1e-9)
    dyaw = torch.remainder(q[:, 2] - p[:, 2] - theta + np.pi, 2 * np.pi) - np.pi
    assert torch.allclose(dyaw, torch.zeros(16, dtype=torch.float64), atol=1e-9)
    assert torch.allclose(q[:, 3:], p[:, 3:], atol=1e-9)


def test_targets_and_compose_are_inverse():
    rng = np.random.default_rng(1)
    s, s2 = torch.tensor(rng.normal(size=(8, 7))), torch.tensor(rng.normal(size=(8, 7)))
    back = DynamicsModel.compose(s, DynamicsModel.targets(s, s2))
    assert torch.allclose(back[:, :2], s2[:, :2]) and torch.allclose(back[:, 3:], s2[:, 3:])


def test_a_short_fit_beats_constant_velocity_on_held_out_data(car_rollouts):
    cfg = FitConfig(epochs=25, patience=25, model=DynamicsConfig(hidden=64, layers=2))
    model, history, _, held = fit(car_rollouts, cfg, progress=False)
    assert history[-1]["train_mse"] < 0.5 * history[0]["train_mse"], "the loss falls"
    learned = np.median(open_loop_errors(model, held, 10)["position_m"])
    baseline = np.median(constant_velocity_position_error(held, 10, 0.1))
    assert learned < 0.5 * baseline, (learned, baseline)


def test_rollouts_hold_physics_transitions(car_rollouts, tmp_path):
    r = car_rollouts
    assert r.state.shape[1] == 7 and r.action.shape[1] == 2 and len(r) > 500
    same_ep = (r.episode[1:] == r.episode[:-1]) & (r.step[1:] == r.step[:-1] + 1)
    assert np.array_equal(r.next_state[:-1][same_ep], r.state[1:][same_ep]), "chained"
    assert set(np.unique(r.mode)) == {0, 1, 2}
    path = r.save(tmp_path / "r.npz")
    back = Rollouts.load(path)
    assert np.array_equal(back.state, r.state) and back.robot == "car"
    assert (tmp_path / "r.json").is_file()


def test_checkpoint_round_trip_is_exact(tmp_path):
    model = random_model().float()
    path = save_dynamics(tmp_path / "d.pt", model, "car")
    loaded, meta = load_dynamics(path, robot="car")
    x, u = torch.randn(5, 7), torch.randn(5, 2)
    assert torch.equal(model.predict(x, u), loaded.predict(x, u))
    assert meta["robot"] == "car" and "git" in meta


def test_bad_checkpoints_are_clear_errors(tmp_path):
    path = save_dynamics(tmp_path / "d.pt", random_model().float(), "car")
    with pytest.raises(CheckpointError, match="robot 'car', not 'dubins'"):
        load_dynamics(path, robot="dubins")
    corrupt = tmp_path / "corrupt.pt"
    corrupt.write_bytes(path.read_bytes()[:200])
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_dynamics(corrupt)
    with pytest.raises(CheckpointError, match="fit_dynamics --robot car"):
        load_dynamics(tmp_path / "missing.pt", robot="car")
    torch.save({"format": "something else"}, tmp_path / "other.pt")
    with pytest.raises(CheckpointError, match="is not a"):
        load_dynamics(tmp_path / "other.pt")
