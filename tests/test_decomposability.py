"""Crowd next-state predictors and the decomposability study."""
import numpy as np
import pytest
import torch

from experiments import decomposability
from sncbf_mj.models.crowd_predictors import PREDICTORS, PredictorConfig, make_predictor, nearest_neighbours
from sncbf_mj.training.crowd_prediction import DT, FitConfig, errors, fit_predictor, simulate_crowd, windows


def crowd_histories(n=7, k=8, seed=0):
    g = torch.Generator().manual_seed(seed)
    pos = torch.rand((n, 1, 2), generator=g) * 6.0
    vel = torch.randn((n, 1, 2), generator=g)
    t = torch.arange(k, dtype=torch.float32)[None, :, None] * DT
    return torch.cat([pos + vel * t, vel.expand(-1, k, -1)], dim=-1)


@pytest.mark.parametrize("name", PREDICTORS)
def test_predictions_follow_a_permutation_of_the_pedestrians(name):
    torch.manual_seed(0)
    model = make_predictor(name)
    for p in model.parameters():  # away from the zero-initialised residual head
        torch.nn.init.normal_(p, std=0.3)
    h = crowd_histories()
    perm = torch.randperm(len(h))
    assert torch.allclose(model(h)[perm], model(h[perm]), atol=1e-5)


def test_icsm_neighbour_pooling_ignores_order_and_far_pedestrians():
    h = crowd_histories(n=5)
    far = h.clone()[:1]
    far[..., :2] += 100.0  # a pedestrian far beyond the radius
    nb, mask = nearest_neighbours(h[None], 3.0, 16)
    nb2, mask2 = nearest_neighbours(torch.cat([h, far])[None], 3.0, 16)
    assert torch.equal(mask2[0, :5].sum(-1), mask[0].sum(-1))
    torch.manual_seed(1)
    model = make_predictor("icsm")
    for p in model.parameters():
        torch.nn.init.normal_(p, std=0.3)
    assert torch.allclose(model(torch.cat([h, far]))[:5], model(h), atol=1e-5)


def test_a_model_fitted_on_a_constant_velocity_crowd_reaches_near_zero_error():
    rng = np.random.default_rng(0)
    t = np.arange(60)[:, None, None] * DT
    pos0, vel = rng.uniform(-5, 5, (1, 6, 2)), rng.uniform(-1, 1, (1, 6, 2))
    states = np.concatenate([pos0 + vel * t, np.broadcast_to(vel, (60, 6, 2))], axis=-1)
    hist, nxt = windows(states, 8)
    model = make_predictor("csm")
    for p in model.head[-1].parameters():  # start away from the exact answer
        torch.nn.init.normal_(p, std=0.5)
    before = errors(model, states, 8, range(10, 50, 5), horizons=(1,))[1]["mean_error"]
    fit_predictor(model, hist, nxt, FitConfig(steps=300, lr=3e-3), torch.Generator().manual_seed(0))
    after = errors(model, states, 8, range(10, 50, 5), horizons=(1,))[1]["mean_error"]
    assert after < 0.02 < before


def test_max_norm_matches_a_hand_computed_value():
    class Fixed(torch.nn.Module):  # predicts velocity (1, 0) for everyone
        def forward(self, h):
            return torch.tensor([[1.0, 0.0]]).expand(h.shape[0], 2)
    # two pedestrians at rest at (0, 0) and (5, 0): the truth stays there, speed 0
    states = np.zeros((12, 2, 4))
    states[:, 1, 0] = 5.0
    e = errors(Fixed(), states, 8, [8], horizons=(1, 2))
    # one step: position off by 0.1 m, velocity off by 1 m/s -> inf-norm 1.0 each
    assert e[1]["max_norm"] == pytest.approx(1.0) and e[1]["mean_error"] == pytest.approx(1.0)
    assert e[2]["max_norm"] == pytest.approx(1.0)  # 0.2 m and 1 m/s


def test_orca_crowd_data_have_the_documented_shapes():
    s = simulate_crowd(10, 30, np.random.default_rng(0))
    assert s.shape == (30, 10, 4)
    hist, nxt = windows(s, 8)
    assert hist.shape == (22, 10, 8, 4) and nxt.shape == (22, 10, 4)
    assert np.allclose(nxt[0, :, :2], hist[0, :, -1, :2] + nxt[0, :, 2:] * DT, atol=1e-5)


def test_the_experiment_runs_at_a_tiny_size(tmp_path, monkeypatch):
    monkeypatch.setattr(decomposability, "RESULTS_DIR", tmp_path)
    out = decomposability.main(decomposability.parse_args(
        ["--seeds", "2", "--train-episodes", "2", "--episode-steps", "40", "--steps", "20",
         "--densities", "6", "30", "--test-steps", "30", "--workers", "1", "--no-progress"]))
    run = tmp_path / "decomposability" / "default"
    for f in ("errors.csv", "summary.json", "table.txt", "fig3_trajectories.png", "fig3_error.png"):
        assert (run / f).is_file()
    assert set(out["summary"]) == set(PREDICTORS)
    assert out["summary"]["csm"]["30"]["h5"]["max_norm"]["seeds"] == 2
