"""The decrease term (training.losses.decrease_loss, Trainer.best_next_barrier): for the
best of sampled actions through the learned dynamics, B(x') >= (1 - kappa dt) B(x)."""
import numpy as np
import pytest
import torch

from conftest import DistanceBarrier, barrier_training
from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.models.barrier import SNCBF, SNCBFConfig
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.robots.registry import make_robot
from sncbf_mj.training.barrier_data import PairData
from sncbf_mj.training.losses import LossConfig, decrease_loss, total_loss
from sncbf_mj.training.trainer import PairTensors, TrainConfig, Trainer


def standing_at(x: float) -> np.ndarray:
    """(8, 4) history of a pedestrian standing at (x, 0)."""
    return np.tile([x, 0.0, 0.0, 0.0], (8, 1))


def pairs(rows) -> PairData:
    """rows: (ego state (7,), obstacle history (8, 4)) pairs, each its own next pair."""
    x = np.array([r[0] for r in rows])
    h = np.array([r[1] for r in rows])
    z = np.zeros(len(rows), dtype=int)
    safe = np.zeros(len(rows), dtype=bool)
    return PairData(x, h, safe, x, h, safe, z, z, z)


def car_trainer(data: PairData, model: SNCBF, **loss) -> Trainer:
    dynamics = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")[0]
    return Trainer(model, PairTensors(data), TrainConfig(decrease_actions=64), dt=0.1,
                   loss=LossConfig(**loss), dynamics=dynamics, robot=make_robot("car"))


def test_the_decrease_loss_is_zero_where_an_action_keeps_the_barrier_and_positive_where_none_can():
    rest = np.zeros(7)  # at rest, a pedestrian 3 m ahead: braking keeps B = 2
    fast = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0])  # 2 m/s, 1.3 m from it: B = 0.3
    trainer = car_trainer(pairs([(rest, standing_at(3.0)), (fast, standing_at(1.3))]),
                          DistanceBarrier(7, 8, barrier_training()), decrease_weight=1.0)
    torch.manual_seed(0)
    best = trainer.best_next_barrier(torch.arange(2))
    b = torch.tensor([2.0, 0.3])
    per_row = [decrease_loss(b[i:i + 1], best[i:i + 1], trainer.loss, 0.1).item() for i in range(2)]
    assert best[0] >= 2.0 - 1e-3  # some action (braking, reversing) keeps its distance
    assert best[1] < 0.3 - 0.05  # no action stops a 2 m/s car within 0.1 s
    assert per_row[0] == 0.0 and per_row[1] > 0.5


def test_training_with_the_decrease_term_reports_it_and_lowers_it():
    rng = np.random.default_rng(0)
    rows = []
    for _ in range(400):
        x = np.zeros(7)
        x[3] = rng.uniform(0.0, 2.0)
        rows.append((x, standing_at(rng.uniform(0.8, 4.0))))
    data = pairs(rows)
    model = SNCBF(7, 8, barrier_training(), SNCBFConfig(16, 16, 16))
    model.set_ego_normalisation(torch.as_tensor(data.x, dtype=torch.float32))
    trainer = car_trainer(data, model, decrease_weight=1.0, weights=(0.0, 0.0, 0.0))
    trainer.cfg = TrainConfig(steps_per_epoch=20, batch_size=128, decrease_actions=8)
    trainer.train_epochs(4, "initial", progress=False)
    first, last = trainer.history[0], trainer.history[-1]
    assert "decrease" in first and last["decrease"] < 0.5 * first["decrease"]


def test_the_decrease_term_needs_the_dynamics():
    data = pairs([(np.zeros(7), standing_at(3.0))])
    with pytest.raises(ValueError, match="needs the learned dynamics"):
        Trainer(DistanceBarrier(7, 8, barrier_training()), PairTensors(data), TrainConfig(),
                dt=0.1, loss=LossConfig(decrease_weight=1.0))
    with pytest.raises(ValueError, match="no sampled next states"):
        b = torch.zeros(1)
        total_loss(b, torch.zeros(1, dtype=torch.bool), b, torch.ones(1, dtype=torch.bool),
                   LossConfig(decrease_weight=1.0), 0.1)


def test_graded_margins_ask_b_to_follow_the_grade_on_graded_pairs_only():
    from sncbf_mj.training.losses import grade_loss
    cfg = LossConfig(grade_weight=1.0)
    grade = torch.tensor([1.0, 0.5, 0.2])
    unsafe = torch.zeros(3, dtype=torch.bool)
    on_grade = torch.tensor([0.3, 0.05, 0.02])  # ungraded pair far above gamma: no cost
    loss, terms = total_loss(on_grade, unsafe, on_grade, torch.zeros(3, dtype=torch.bool),
                             cfg, 0.1, grade=grade)
    assert terms["safe"] == pytest.approx(0.0, abs=1e-7) and terms["grade"] == pytest.approx(0.0, abs=1e-7)
    above = torch.tensor([0.3, 0.1, 0.1])  # graded pairs at gamma: above their margins
    assert grade_loss(above, grade, 0.1).item() == pytest.approx((0.05 + 0.08) / 2)
    below = torch.tensor([0.3, 0.0, 0.0])
    _, terms = total_loss(below, unsafe, below, torch.zeros(3, dtype=torch.bool), cfg, 0.1, grade=grade)
    assert terms["safe"] == pytest.approx((0.05 + 0.02) / 3)
    with pytest.raises(ValueError, match="grade"):
        total_loss(below, unsafe, below, torch.zeros(3, dtype=torch.bool), cfg, 0.1)


class RadiusBarrier(DistanceBarrier):
    """B = distance to the obstacle less a learnable radius (1 m)."""

    def __init__(self, *args):
        super().__init__(*args)
        self.radius = torch.nn.Parameter(torch.tensor(1.0))

    def head_from(self, ego_code, hist_code):
        return torch.linalg.norm(ego_code + hist_code, dim=-1) - self.radius


def test_the_backup_form_shrinks_the_set_at_a_doomed_state_where_the_attached_term_widens_it():
    """LossConfig.decrease_backup: B* carries no gradient, so descent on the term lowers B
    at a state whose best successor is low; with the gradient through B* the term is met
    by raising B everywhere (a smaller radius), the set widening ahead."""
    fast = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0])  # 2 m/s, 1.3 m from it: doomed
    descent = {}
    for backup in (False, True):
        model = RadiusBarrier(7, 8, barrier_training())
        trainer = car_trainer(pairs([(fast, standing_at(1.3))]), model, decrease_weight=1.0,
                              decrease_backup=backup)
        best = trainer.best_next_barrier(torch.arange(1))
        assert best.requires_grad is (not backup)
        b = model(trainer.data.x, trainer.data.h)
        decrease_loss(b, best, trainer.loss, 0.1).backward()
        descent[backup] = -model.radius.grad.item()  # the radius's change under descent
    assert descent[True] > 0.0  # the radius grows: B falls at the doomed state
    assert descent[False] < 0.0  # the radius shrinks: B rises, there and ahead


def test_the_backup_form_leaves_a_flat_barrier_alone_inside_and_outside_the_set():
    """A barrier that keeps its value under the best action meets the backup wherever it
    is (the margin form would push a flat B below gamma down without end)."""
    cfg = LossConfig(decrease_weight=1.0, decrease_backup=True)
    for level in (0.05, -0.3):
        flat = torch.full((4,), level)
        assert decrease_loss(flat, flat, cfg, 0.1).item() == 0.0
    assert decrease_loss(torch.full((4,), 0.05), torch.full((4,), 0.05),
                         LossConfig(decrease_weight=1.0), 0.1).item() > 0.0
    falling = decrease_loss(torch.tensor([0.3, -0.2]), torch.tensor([0.1, -0.6]), cfg, 0.1)
    assert falling.item() == pytest.approx((2.0 - 0.3) / 2)  # only the pair inside the set


def test_the_joint_decrease_target_takes_the_best_action_for_both_pedestrians_of_a_scene():
    """TrainConfig.decrease_target "joint": a car at rest between two pedestrians 1.05 m ahead and
    behind can back away from either alone (B* above its 0.05) but from neither together:
    the joint B* is the stop action's, while a pair alone in its world keeps its own B*."""
    rest = np.zeros(7)
    x = np.array([rest, rest, rest])
    h = np.array([standing_at(1.05), standing_at(-1.05), standing_at(1.05)])
    safe = np.zeros(3, dtype=bool)
    world, pedestrian = np.array([0, 0, 1]), np.array([0, 1, 0])
    data = PairData(x, h, safe, x, h, safe, world, pedestrian, np.zeros(3, dtype=int))
    dynamics = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")[0]
    best = {}
    for joint in (False, True):  # the same seed: the same sampled actions
        trainer = Trainer(DistanceBarrier(7, 8, barrier_training()), PairTensors(data),
                          TrainConfig(decrease_actions=64,
                                      decrease_target="joint" if joint else "own"), dt=0.1,
                          loss=LossConfig(decrease_weight=1.0), dynamics=dynamics,
                          robot=make_robot("car"))
        best[joint] = trainer.best_next_barrier(torch.arange(3))
    assert (best[False][:2] > 0.06).all()  # alone, reversing or driving on gains distance
    assert (best[True][:2] <= 0.05 + 1e-3).all() and (best[True][:2] > 0.04).all()
    assert best[True][2] == best[False][2]
    # appended pairs keep their siblings, shifted to their new rows
    rows = trainer.data.add_pairs(data)
    assert trainer.data.sibling[rows].tolist() == [rows[1], rows[0], -1]


def test_the_aggregate_target_leaves_a_far_pedestrians_barrier_alone():
    """TrainConfig.decrease_target: a car at rest with one pedestrian 1.05 m ahead and one
    3 m behind. The joint best action (backing away) keeps both, but only just the near
    one: "joint" asks the far pedestrian's B = 2 to fall to that B* and is violated there;
    "aggregate" asks it of min(B_far, B_near) = 0.05, which the backing keeps."""
    rest = np.zeros(7)
    x = np.array([rest, rest])
    h = np.array([standing_at(1.05), standing_at(-3.0)])
    safe = np.zeros(2, dtype=bool)
    data = PairData(x, h, safe, x, h, safe, np.array([0, 0]), np.array([0, 1]),
                    np.zeros(2, dtype=int))
    dynamics = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")[0]
    loss = LossConfig(decrease_weight=1.0, decrease_backup=True)
    per_row = {}
    for target in ("own", "joint", "aggregate"):
        trainer = Trainer(DistanceBarrier(7, 8, barrier_training()), PairTensors(data),
                          TrainConfig(decrease_actions=64, decrease_target=target), dt=0.1,
                          loss=loss, dynamics=dynamics, robot=make_robot("car"))
        rows, ref = torch.arange(2), torch.zeros(2, 3)
        b = trainer.model(trainer.data.x, trainer.data.h, ref)
        best = trainer.best_next_barrier(rows)
        kept = trainer.decreasing_barrier(rows, b, ref)
        per_row[target] = [decrease_loss(kept[i:i + 1], best[i:i + 1], loss, 0.1).item()
                           for i in range(2)]
        if target == "aggregate":
            assert kept.tolist() == pytest.approx([0.05, 0.05], abs=1e-6)
    assert per_row["own"] == [0.0, 0.0]
    assert per_row["joint"][0] == 0.0 and per_row["joint"][1] > 5.0  # 2 m pulled to ~0.06
    assert per_row["aggregate"] == [0.0, 0.0]
    with pytest.raises(ValueError, match="decrease_target"):
        TrainConfig(decrease_target="both")


def test_the_stop_target_asks_every_pedestrian_for_the_same_backup_action():
    """TrainConfig.decrease_target "stop": B* is the stop action's successor alone. A car
    at rest 1.05 m from a standing pedestrian keeps B = 0.05 by stopping, while its own
    best action (backing away) reaches more."""
    data = pairs([(np.zeros(7), standing_at(1.05))])
    dynamics = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")[0]
    best = {}
    for target in ("own", "stop"):
        trainer = Trainer(DistanceBarrier(7, 8, barrier_training()), PairTensors(data),
                          TrainConfig(decrease_actions=64, decrease_target=target), dt=0.1,
                          loss=LossConfig(decrease_weight=1.0), dynamics=dynamics,
                          robot=make_robot("car"))
        best[target] = trainer.best_next_barrier(torch.arange(1)).item()
    assert best["stop"] == pytest.approx(0.05, abs=2e-3)
    assert best["own"] > best["stop"] + 0.01


def test_a_transplanted_pedestrian_stands_to_its_new_ego_as_to_its_own():
    """training.trainer.transplant: 1 m ahead of an ego at the origin facing +x, walking at
    it at 1 m/s; moved to an ego at (2, 3) facing +y, it is 1 m ahead of that one, at
    (2, 4), walking at it along -y."""
    from sncbf_mj.training.trainer import transplant
    h = torch.tensor([[[1.0, 0.0, -1.0, 0.0]]])
    src = torch.zeros(1, 7)
    dst = torch.tensor([[2.0, 3.0, np.pi / 2, 0, 0, 0, 0]])
    assert transplant(h, src, dst)[0, 0].tolist() == pytest.approx([2.0, 4.0, 0.0, -1.0], abs=1e-6)


def test_a_composed_scene_adds_transplanted_pedestrians_at_their_donors_distances():
    """TrainConfig.decrease_composed: each decrease row's scene holds its own pedestrian,
    its sibling's and the transplants, each as far from the row's ego as from its donor's."""
    rng = np.random.default_rng(0)
    n = 6
    x = np.zeros((n, 7))
    x[:, :3] = rng.uniform(-2, 2, (n, 3))
    h = np.stack([standing_at(0.0) for _ in range(n)])
    h[:, :, :2] = x[:, None, :2] + rng.uniform(-1.5, 1.5, (n, 1, 2))
    safe = np.zeros(n, dtype=bool)
    world, pedestrian = np.repeat(np.arange(3), 2), np.tile([0, 1], 3)
    data = PairData(x, h, safe, x, h, safe, world, pedestrian, np.zeros(n, dtype=int))
    dynamics = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")[0]
    trainer = Trainer(DistanceBarrier(7, 8, barrier_training()), PairTensors(data),
                      TrainConfig(decrease_target="aggregate", decrease_composed=3), dt=0.1,
                      loss=LossConfig(decrease_weight=1.0, decrease_backup=True),
                      dynamics=dynamics, robot=make_robot("car"))
    rows = torch.arange(n)
    scene_h, scene_h2 = trainer.decrease_scene(rows)
    assert scene_h.shape == scene_h2.shape == (n, 5, 8, 4)
    assert torch.equal(scene_h[:, 0], trainer.data.h[rows])
    assert torch.equal(scene_h[:, 1], trainer.data.h[trainer.sibling_of(rows)])
    gaps = torch.linalg.norm(scene_h[:, 2:, -1, :2] - trainer.data.x[rows, None, :2], dim=-1)
    donor_gaps = torch.linalg.norm(trainer.data.h[:, -1, :2] - trainer.data.x[:, :2], dim=-1)
    for g in gaps.flatten():  # every transplant sits at some donor's distance
        assert torch.isclose(donor_gaps, g, atol=1e-5).any()
    kept = trainer.decreasing_barrier(rows, torch.full((n,), 5.0), torch.zeros(n, 3),
                                      (scene_h, scene_h2))
    assert torch.allclose(kept, torch.linalg.norm(scene_h[:, 1:, -1, :2] - trainer.data.x[
        rows, None, :2], dim=-1).min(dim=1).values - 1.0, atol=1e-5)
    with pytest.raises(ValueError, match="decrease_composed"):
        TrainConfig(decrease_composed=2)


def test_the_decrease_quantile_asks_what_a_share_of_the_actions_keeps():
    """TrainConfig.decrease_quantile q < 1: B* is the q-quantile of the sampled actions'
    successor B, not the best one's. A car at 2 m/s heading at a pedestrian 1.5 m ahead
    keeps more distance by its best action than by its median one."""
    data = pairs([(np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0]), standing_at(1.5))])
    dynamics = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")[0]
    best = {}
    for q in (1.0, 0.5):
        trainer = Trainer(DistanceBarrier(7, 8, barrier_training()), PairTensors(data),
                          TrainConfig(decrease_actions=64, decrease_quantile=q), dt=0.1,
                          loss=LossConfig(decrease_weight=1.0), dynamics=dynamics,
                          robot=make_robot("car"))
        best[q] = trainer.best_next_barrier(torch.arange(1)).item()
    assert best[0.5] < best[1.0] - 0.005
    assert 0.5 - 0.25 < best[0.5] < 0.5  # the median action still closes in, within 0.1 s
    for bad in (0.0, 1.5):
        with pytest.raises(ValueError, match="decrease_quantile"):
            TrainConfig(decrease_quantile=bad)
    with pytest.raises(ValueError, match="--decrease-quantile 1"):
        TrainConfig(decrease_quantile=0.5, decrease_target="stop")


def test_the_discounted_backup_lifts_a_plateau_at_zero_and_still_sinks_a_doomed_state():
    """LossConfig.decrease_discount lambda: target T = (1 - lambda) gamma + lambda
    min(gamma, B*). The plain backup form is met by B = 0 where B* = 0 (a plateau); the
    discounted one asks B <= (1 - lambda) gamma there, so the safe hinge can lift it, leaves
    a flat B = gamma with B* = gamma alone, and still lowers B where B* = -gamma."""
    plain = LossConfig(decrease_weight=1.0, decrease_backup=True)
    discounted = LossConfig(decrease_weight=1.0, decrease_backup=True, decrease_discount=0.9)
    g = plain.gamma

    def loss(cfg, b, b_best):
        return decrease_loss(torch.tensor([b]), torch.tensor([b_best]), cfg, 0.1).item()

    assert loss(plain, 0.0, 0.0) == 0.0 and loss(discounted, 0.0, 0.0) == 0.0
    assert loss(plain, 0.005, 0.0) > 0.0  # the plain form holds B at the plateau ...
    assert loss(discounted, 0.005, 0.0) == 0.0  # ... the discounted one lets it rise to 0.01
    assert loss(discounted, 0.05, 0.0) == pytest.approx((0.05 - 0.1 * g) / 0.1, rel=1e-4)
    assert loss(discounted, g, g) == pytest.approx(0.0, abs=1e-5)  # a flat barrier inside
    assert loss(discounted, g, -g) == pytest.approx(2 * 0.9 * g / 0.1, rel=1e-4)  # doomed
    with pytest.raises(ValueError, match="--decrease-backup"):
        LossConfig(decrease_weight=1.0, decrease_discount=0.9)
    with pytest.raises(ValueError, match="decrease_discount"):
        LossConfig(decrease_backup=True, decrease_discount=1.0)
