"""B-MA-CBF: the max-pooled neighbour barrier, its data and its deployment."""
import numpy as np
import pytest
import torch

from sncbf_mj.controllers.base import aggregated_barrier
from sncbf_mj.models.barrier import BarrierTraining
from sncbf_mj.models.barrier_checkpoint import load_sncbf, save_sncbf
from sncbf_mj.models.bmacbf import BMACBF, PAD_DISTANCE, neighbour_set
from sncbf_mj.training.barrier_data import PairData, to_neighbour_sets


def model(seed=0):
    torch.manual_seed(seed)
    m = BMACBF(6, BarrierTraining(gamma=0.1, sensing_radius=3.0))
    for p in m.parameters():
        torch.nn.init.normal_(p, std=0.4)
    return m


def scene(n=5, seed=0):
    g = torch.Generator().manual_seed(seed)
    x = torch.tensor([[0.3, -0.2, 0.4, 1.0, 0.1, 0.0]])
    h = torch.cat([torch.rand((1, n, 2), generator=g) * 4 - 2, torch.randn((1, n, 2), generator=g)], -1)
    return x, h


def test_output_does_not_depend_on_the_order_of_the_neighbours():
    m, (x, h) = model(), scene()
    assert torch.allclose(m(x, h), m(x, h[:, torch.randperm(h.shape[1])]), atol=1e-6)


def test_invariant_to_a_common_rotation_and_translation():
    m, (x, h) = model(), scene()
    a, t = 0.9, torch.tensor([5.0, -3.0])
    rot = torch.tensor([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]], dtype=torch.float32)
    x2 = x.clone()
    x2[:, :2] = x[:, :2] @ rot.T + t
    x2[:, 2] = x[:, 2] + a
    h2 = torch.cat([h[..., :2] @ rot.T + t, h[..., 2:] @ rot.T], -1)
    assert torch.allclose(m(x, h), m(x2, h2), atol=1e-5)


def test_padding_with_far_away_dummies_changes_nothing():
    m, (x, h) = model(), scene(n=4)
    states = h[0].numpy()
    padded = neighbour_set(states, x[0, :2].numpy(), 10.0, 12)  # 4 real + 8 dummies
    assert padded.shape == (12, 4) and np.all(padded[4:, 0] > PAD_DISTANCE / 2)
    assert torch.allclose(m(x, h), m(x, torch.as_tensor(padded, dtype=torch.float32)[None]), atol=1e-6)


def test_checkpoint_round_trip_keeps_the_architecture(tmp_path):
    m, (x, h) = model(), scene()
    save_sncbf(tmp_path / "b.pt", m, "car")
    loaded, meta = load_sncbf(tmp_path / "b.pt", robot="car")
    assert isinstance(loaded, BMACBF) and meta["architecture"] == "bmacbf"
    assert torch.allclose(loaded(x, h), m(x, h))


def test_pairs_become_one_set_per_step_unsafe_if_any_pedestrian_touches():
    k = 3
    # step 0: pedestrians 0 and 1 sensed, 1 in contact; step 1: pedestrian 0 alone
    hist = np.zeros((3, k, 4))
    hist[:, -1, :2] = [[1.0, 0.0], [0.0, 0.5], [2.0, 0.0]]
    pairs = PairData(x=np.zeros((3, 6)), h=hist, unsafe=np.array([False, True, False]),
                     x2=np.zeros((3, 6)), h2=hist.copy(), unsafe2=np.array([False, False, False]),
                     world=np.array([0, 0, 1]), pedestrian=np.array([0, 1, 0]),
                     episode=np.zeros(3, dtype=int))
    sets = to_neighbour_sets(pairs, 4)
    assert len(sets) == 2 and sets.unsafe.tolist() == [True, False]
    assert np.allclose(sets.h[0, :2, :2], [[0.0, 0.5], [1.0, 0.0]])  # nearest first
    assert np.all(sets.h[0, 2:, 0] > PAD_DISTANCE / 2) and set(sets.pedestrian) == {-1}


def test_the_sampling_controller_scores_a_pooled_barrier_once_per_candidate():
    m = model()
    histories = np.zeros((7, 2, 4))
    histories[:, -1, :2] = np.random.default_rng(0).uniform(-2, 2, (7, 2))
    histories[6, -1, :2] = [50.0, 50.0]  # beyond the sensing radius
    states = torch.zeros((9, 6))
    states[:, 0] = torch.linspace(-1, 1, 9)
    agg = aggregated_barrier(m, states, np.zeros(6), histories, 3.0, 0.1)
    expected = torch.clamp(torch.clamp(m(states, torch.as_tensor(
        neighbour_set(histories[:, -1], np.zeros(2), 3.0, 12), dtype=torch.float32)[None].expand(9, -1, -1),
        torch.zeros((9, 3))), max=0.1) / 0.1, min=0.0)
    assert agg.shape == (9,) and torch.allclose(agg, expected.detach(), atol=1e-4)
