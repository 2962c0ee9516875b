"""SN-CBF: losses, learning, boundary refinement, invariance, checkpoints, aggregation."""
import dataclasses

import numpy as np
import pytest
import torch

from conftest import barrier_training, place, standing_crowd
from sncbf_mj.models.dynamics_checkpoint import CheckpointError, load_dynamics
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.models.aggregate import aggregate
from sncbf_mj.models.barrier_checkpoint import load_sncbf, save_sncbf
from sncbf_mj.training.barrier_data import PairData
from sncbf_mj.training.losses import LossConfig, cbf_loss, safe_loss, total_loss, unsafe_loss
from sncbf_mj.models.barrier import SNCBF, SNCBFConfig
from sncbf_mj.training.refinement import pre_contact, refine_round, viable
from sncbf_mj.controllers.privileged_planner import plan_library
from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.training.trainer import PAPER_TRAINING, PairTensors, TrainConfig, Trainer, quality

G = 0.1


def test_hinge_terms_are_zero_exactly_where_they_should_be():
    # safe pairs need B >= gamma; unsafe need B <= -gamma
    assert safe_loss(torch.tensor([G, 0.5, 3.0]), G) == 0
    assert safe_loss(torch.tensor([G - 0.01]), G) == pytest.approx(0.01)
    assert unsafe_loss(torch.tensor([-G, -2.0]), G) == 0
    assert unsafe_loss(torch.tensor([0.0]), G) == pytest.approx(G)
    cfg = LossConfig(gamma=G, kappa=1.0)
    # Bdot + kappa B >= gamma is satisfied: B = 1 -> 1, Bdot = 0
    assert cbf_loss(torch.tensor([1.0]), torch.tensor([1.0]), cfg, 0.1) == 0
    # B = 0.5 -> 0.4 in 0.1 s: Bdot = -1, -Bdot - B = 0.5, loss = 0.6
    assert cbf_loss(torch.tensor([0.5]), torch.tensor([0.4]), cfg, 0.1) == pytest.approx(0.6)
    empty = torch.zeros(0)
    assert safe_loss(empty, G) == 0 and unsafe_loss(empty, G) == 0


def test_gradients_reach_every_parameter():
    torch.manual_seed(0)
    model = SNCBF(7, 8, barrier_training(), SNCBFConfig(16, 16, 16))
    x, h = torch.randn(32, 7), torch.randn(32, 8, 4)
    unsafe = torch.arange(32) % 4 == 0
    b = model(x, h)
    loss, _ = total_loss(b, unsafe, model(x + 0.1, h + 0.1), torch.ones(32, dtype=bool),
                         LossConfig(gamma=1.0), 0.1)
    loss.backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and p.grad.abs().sum() > 0, name


def synthetic_pairs(n, seed):
    """Robots and obstacles at random; unsafe iff the obstacle is within 0.6 m."""
    rng = np.random.default_rng(seed)
    x = np.zeros((n, 7))
    x[:, :2] = rng.uniform(-3, 3, (n, 2))
    x[:, 2] = rng.uniform(-np.pi, np.pi, n)
    x[:, 3] = rng.uniform(0, 1, n)
    dist = np.where(rng.random(n) < 0.3, rng.uniform(0, 0.6, n), rng.uniform(0.6, 3, n))
    ang = rng.uniform(-np.pi, np.pi, n)
    last = x[:, :2] + dist[:, None] * np.stack([np.cos(ang), np.sin(ang)], 1)
    v = rng.normal(0, 0.7, (n, 2))
    t = np.arange(-7, 1) * 0.1
    h = np.concatenate([last[:, None] + v[:, None] * t[None, :, None],
                        np.repeat(v[:, None], 8, 1)], axis=2)
    z = np.zeros(n, dtype=int)
    return PairData(x, h, dist < 0.6, x, h, dist < 0.6, z, z, np.arange(n) % 10)


def test_training_separates_safe_from_unsafe():
    torch.manual_seed(0)
    train, test = synthetic_pairs(3000, 0), synthetic_pairs(1000, 1)
    model = SNCBF(7, 8, barrier_training(), SNCBFConfig(32, 32, 32))
    model.set_ego_normalisation(torch.as_tensor(train.x, dtype=torch.float32))
    tensors = PairTensors(train)
    tensors.has_next[:] = False  # no transitions here: this test is about the two classes
    trainer = Trainer(model, tensors, TrainConfig(steps_per_epoch=40, batch_size=256), dt=0.1)
    before = quality(model, test, LossConfig(), 0.1)
    trainer.train_epochs(6, "initial", progress=False)
    after = quality(model, test, LossConfig(), 0.1)
    first, last = trainer.history[0], trainer.history[-1]
    assert last["safe"] + last["unsafe"] < 0.3 * (first["safe"] + first["unsafe"])
    assert after["safe_accuracy"] > 0.9 and after["unsafe_accuracy"] > 0.85, (before, after)


def test_cosine_decay_ends_each_phase_at_the_final_learning_rate():
    train = synthetic_pairs(600, 0)
    for lr_final in (1.0, 0.05):
        model = SNCBF(7, 8, barrier_training(), SNCBFConfig(16, 16, 16))
        trainer = Trainer(model, PairTensors(train),
                          TrainConfig(steps_per_epoch=5, batch_size=64, lr_final=lr_final), dt=0.1)
        seen = []
        step = trainer.opt.step
        trainer.opt.step = lambda *a, **k: (seen.append(trainer.opt.param_groups[0]["lr"]),
                                            step(*a, **k))
        trainer.train_epochs(3, "initial", progress=False)
        assert seen[0] == pytest.approx(2e-3) and seen[-1] == pytest.approx(2e-3 * lr_final)
        assert all(a >= b for a, b in zip(seen, seen[1:]))


def test_barrier_is_unchanged_when_the_scene_is_rotated_and_translated():
    torch.manual_seed(1)
    model = SNCBF(7, 8, barrier_training()).double()
    x, h = torch.randn(20, 7, dtype=torch.float64), torch.randn(20, 8, 4, dtype=torch.float64)
    ref = torch.randn(20, 3, dtype=torch.float64)
    th, shift = 0.8, torch.tensor([2.0, -5.0], dtype=torch.float64)
    R = torch.tensor([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]], dtype=torch.float64)

    def move(pose_xy):
        return pose_xy @ R.T + shift

    x2, h2, ref2 = x.clone(), h.clone(), ref.clone()
    x2[:, :2], x2[:, 2] = move(x[:, :2]), x[:, 2] + th
    ref2[:, :2], ref2[:, 2] = move(ref[:, :2]), ref[:, 2] + th
    h2[..., :2], h2[..., 2:] = move(h[..., :2]), h[..., 2:] @ R.T
    with torch.no_grad():
        assert torch.allclose(model(x, h), model(x2, h2), atol=1e-10)
        assert torch.allclose(model(x, h, ref), model(x2, h2, ref2), atol=1e-10)


def test_factored_head_equals_the_pairwise_forward():
    torch.manual_seed(2)
    model = SNCBF(7, 8, barrier_training())
    ref = torch.randn(1, 3)
    xs, hs = torch.randn(5, 7), torch.randn(3, 8, 4)
    with torch.no_grad():
        table = model.head_from(model.encode_ego(xs, ref.expand(5, 3))[:, None],
                                model.encode_history(hs, ref.expand(3, 3))[None])
        pair = model(xs.repeat_interleave(3, 0), hs.repeat(5, 1, 1), ref.expand(15, 3))
    assert torch.allclose(table.reshape(-1), pair, atol=1e-6)


class ConstantBarrier(SNCBF):
    """B = 0.1 everywhere: every safe pair lies in the boundary band."""

    def head_from(self, ego_code, hist_code):
        return torch.full(torch.broadcast_shapes(ego_code.shape, hist_code.shape)[:-1], 0.1)


class FullThrottleBarrier(SNCBF):
    """B = predicted forward speed: the best action always drives on at full speed."""

    def encode_ego(self, x, ref=None):
        return x[..., 3:4]

    def encode_history(self, h, ref=None):
        return torch.zeros(*h.shape[:-2], 1)

    def head_from(self, ego_code, hist_code):
        return (ego_code + hist_code)[..., 0]


def refine_once(gap, barrier=ConstantBarrier, **cfg):
    """A car at full speed with a standing pedestrian at most `gap` metres ahead of its
    bumper (and not yet touching it)."""
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd()))
    ped_x = 4.0
    place(env, start=(-2.87, 0.0), peds=[(ped_x, 0.0)], goal=(4.5, 3.0))  # gaps step by 0.2 m
    while True:  # accelerate toward it, keep the last state before the gap closes
        world, obs = env.get_world_state(), env.observation()
        front = obs.ego[0] + 0.25
        if ped_x - 0.3 - front <= gap:
            break
        _, info = env.step([2.0, 0.0])
        assert not info.collision, "the scenario must stop short of contact"
    assert ped_x - 0.3 - front > 0
    pairs = PairData(obs.ego[None], obs.obstacles_world[:1], np.array([False]),
                     obs.ego[None], obs.obstacles_world[:1], np.array([False]),
                     np.array([0]), np.array([0]), np.array([0]))
    dynamics, _ = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")
    settings = {**PAPER_TRAINING, "refine_actions": 8, **cfg}  # the paper's check unless overridden
    trainer = Trainer(barrier(7, 8, barrier_training()), PairTensors(pairs), TrainConfig(**settings),
                      dt=env.config.control_dt)
    return refine_round(trainer, env, dynamics, pairs, [world], progress=False), trainer


def test_refinement_adds_a_state_whose_best_action_still_collides():
    # at 2 m/s the car covers 0.2 m per control period and brakes at most ~8 m/s^2, so
    # from within 0.12 m no action avoids the pedestrian
    entry, trainer = refine_once(gap=0.12)
    assert entry["candidates"] == 1 and entry["best_action_collides"] == 1
    assert entry["new_unsafe"] == 2 and trainer.data.unsafe_count() == 2
    assert trainer.data.unsafe[0]  # the checked pair itself moved to D_u
    assert not trainer.data.has_next[1:].any()


def test_refinement_leaves_a_state_that_can_still_stop_safely():
    entry, trainer = refine_once(gap=1.5)
    assert entry["candidates"] == 1 and entry["new_unsafe"] == 0
    assert trainer.data.unsafe_count() == 0


def test_multi_step_check_sees_a_collision_the_one_step_check_misses():
    # 0.45 m ahead at 2 m/s and still accelerating: one period (0.2 m) ends short of the
    # pedestrian, three do not
    one, _ = refine_once(gap=0.45, barrier=FullThrottleBarrier, refine_horizon=1)
    assert one["best_action_collides"] == 0 and one["new_unsafe"] == 0
    three, trainer = refine_once(gap=0.45, barrier=FullThrottleBarrier, refine_horizon=3)
    assert three["best_action_collides"] == 1
    # the start state moves to D_u, and the rollout's states up to the contact join it
    assert three["new_unsafe"] >= 3 and len(trainer.data) == three["new_unsafe"]
    assert trainer.data.unsafe.all() and not trainer.data.has_next[1:].any()


def test_refinement_transitions_chain_the_collision_free_rollout():
    entry, trainer = refine_once(gap=1.5, barrier=FullThrottleBarrier, refine_horizon=3,
                                 refine_transitions=True)
    d = trainer.data
    assert entry["new_unsafe"] == 0 and entry["new_transitions"] == 3 and len(d) == 4
    assert d.has_next.all() and not d.unsafe.any()
    assert torch.equal(d.x[1], d.x[0]) and torch.equal(d.x2[1], d.x[2])
    assert torch.equal(d.x2[2], d.x[3])
    assert (d.x2[1:, 0] > d.x[1:, 0]).all()  # driving on toward the pedestrian


def walker(gap, speed):
    """A car driving at `speed` [m/s command] toward a pedestrian who walks straight at it
    at 1.2 m/s (and does not see it), stopped once at most `gap` [m] separates them."""
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=CrowdConfig(speed_range=(1.2, 1.2))))
    obs = place(env, start=(-3.0, 0.0), goal=(3.5, 0.0), peds=[(3.0, 0.0)])
    env.crowd.goal[:] = [[-4.5, 0.0]]
    while env.min_distance(obs.ego) > gap:
        obs, info = env.step([speed, 0.0])
        assert not info.collision, "the scenario must stop short of contact"
    return env, obs


def test_viability_labels_a_trapped_car_unsafe_and_a_distant_one_safe():
    plans = plan_library(NavigationEnv(NavConfig()).robot, 6)
    env, obs = walker(0.8, 2.0)  # full speed, 0.8 m from a pedestrian walking at it
    assert obs.ego[3] > 1.9 and not viable(env, env.get_world_state(), 0, plans, 10)
    env, obs = walker(3.0, 0.0)  # stopped, 3 m away
    assert viable(env, env.get_world_state(), 0, plans, 10)
    # stopped 1.2 m away: standing still is hit within the horizon, a turn away is not
    env, obs = walker(1.2, 0.0)
    world = env.get_world_state()
    assert not viable(env, world, 0, np.zeros((1, 2)), 10) and viable(env, world, 0, plans, 10)


@pytest.mark.parametrize("gap, speed, doomed", [(0.8, 2.0, True), (3.0, 0.0, False)])
def test_refinement_viability_check_moves_only_trapped_pairs_to_the_unsafe_set(gap, speed, doomed):
    env, obs = walker(gap, speed)
    pairs = PairData(obs.ego[None], obs.obstacles_world[:1], np.array([False]),
                     obs.ego[None], obs.obstacles_world[:1], np.array([False]),
                     np.array([0]), np.array([0]), np.array([0]))
    dynamics, _ = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")
    # a one-period check under full throttle passes both; only viability can tell them apart
    cfg = TrainConfig(**{**PAPER_TRAINING, "refine_actions": 8, "refine_viability_horizon": 10})
    trainer = Trainer(FullThrottleBarrier(7, 8, barrier_training()), PairTensors(pairs), cfg,
                      dt=env.config.control_dt)
    entry = refine_round(trainer, env, dynamics, pairs, [env.get_world_state()], progress=False)
    assert entry["best_action_collides"] == 0
    assert entry["no_escape_plan"] == int(doomed) and bool(trainer.data.unsafe[0]) == doomed


def test_pre_contact_marks_the_approach_of_the_same_pedestrian_only():
    # episode 0, pedestrians 0 and 1 seen at worlds 0..5; pedestrian 0 is in contact
    # from world 4 on (its pair at world 3 enters contact)
    world = np.tile(np.arange(6), 2)
    ped = np.repeat([0, 1], 6)
    unsafe = (ped == 0) & (world >= 4)
    unsafe2 = (ped == 0) & (world >= 3)
    n = len(world)
    pairs = PairData(np.zeros((n, 7)), np.zeros((n, 8, 4)), unsafe, np.zeros((n, 7)),
                     np.zeros((n, 8, 4)), unsafe2, world, ped, np.zeros(n, dtype=int))
    marked = pre_contact(pairs, periods=3)
    assert list(np.flatnonzero(marked)) == [1, 2, 3]
    assert not pre_contact(pairs, periods=0).any()


def test_aggregation_rules():
    b = torch.tensor([[0.5, 2.0, 0.05], [0.5, -0.1, 3.0], [0.0, 1.0, 1.0]])
    agg = aggregate(b, b_clip=0.5)
    assert agg[1] == 0 and agg[2] == 0, "any B <= 0 gives 0"
    assert agg[0] == pytest.approx(0.1)
    far = torch.cat([b, torch.full((3, 1), 5.0)], 1)
    assert torch.equal(aggregate(far, 0.5), agg), "an obstacle with B >= b changes nothing"
    masked = aggregate(b, 0.5, mask=torch.tensor([True, True, False]))
    assert masked[0] == 1.0
    r = aggregate(torch.randn(100, 7) * 3, 0.3)
    assert torch.all((r >= 0) & (r <= 1))


def test_sncbf_checkpoint_round_trip_and_mismatches(tmp_path):
    model = SNCBF(7, 8, barrier_training())
    path = save_sncbf(tmp_path / "b.pt", model, "car", extra={"note": 1})
    loaded, meta = load_sncbf(path, robot="car", history_len=8)
    x, h = torch.randn(4, 7), torch.randn(4, 8, 4)
    assert torch.equal(model(x, h), loaded(x, h)) and meta["extra"]["note"] == 1
    with pytest.raises(CheckpointError, match="not 'dubins'"):
        load_sncbf(path, robot="dubins")
    with pytest.raises(CheckpointError, match="history length k=8, not 4"):
        load_sncbf(path, history_len=4)
    (tmp_path / "bad.pt").write_bytes(b"garbage")
    with pytest.raises(CheckpointError, match="not a readable checkpoint"):
        load_sncbf(tmp_path / "bad.pt")


def test_ensemble_is_the_mean_barrier_through_the_factored_interface(tmp_path):
    from sncbf_mj.models.ensemble import SNCBFEnsemble, load_barrier
    torch.manual_seed(3)
    members = [SNCBF(7, 8, barrier_training()), SNCBF(7, 8, barrier_training(), SNCBFConfig(32, 16, 48))]
    paths = [save_sncbf(tmp_path / f"m{i}.pt", m, "car") for i, m in enumerate(members)]
    ens = load_barrier(f"{paths[0]}, {paths[1]}", robot="car", history_len=8)
    assert isinstance(ens, SNCBFEnsemble) and isinstance(load_barrier(paths[0]), SNCBF)
    ref = torch.randn(1, 3)
    xs, hs = torch.randn(5, 7), torch.randn(3, 8, 4)
    with torch.no_grad():
        table = ens.head_from(ens.encode_ego(xs, ref.expand(5, 3))[:, None],
                              ens.encode_history(hs, ref.expand(3, 3))[None])  # (5, 3)
        x, h = xs.repeat_interleave(3, 0), hs.repeat(5, 1, 1)
        mean = sum(m(x, h, ref.expand(15, 3)) for m in members) / 2
    assert table.shape == (5, 3) and torch.allclose(table.reshape(-1), mean, atol=1e-6)
    assert not torch.allclose(mean, members[0](x, h, ref.expand(15, 3)))
    with pytest.raises(CheckpointError, match="empty checkpoint path"):
        load_barrier(f"{paths[0]},")
    with pytest.raises(ValueError, match="disagree"):
        SNCBFEnsemble([SNCBF(7, 8, barrier_training()), SNCBF(7, 4, barrier_training())])


def test_sampling_goal_data_policy_reverses_toward_a_goal_behind():
    from sncbf_mj.training.barrier_data import DataConfig, nominal_policy
    env = NavigationEnv(NavConfig(n_pedestrians=0))
    obs = place(env, start=(0.0, 0.0), yaw=0.0, goal=(-3.0, 0.0))
    dynamics, _ = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")
    cfg = DataConfig(policies=("sampling_goal",))
    act = nominal_policy(cfg, env.robot, 0, np.random.default_rng(0), dynamics)
    for _ in range(10):
        obs, _ = env.step(act(obs))
    assert obs.ego[0] < -0.3 and obs.ego[3] < -0.5  # backing up toward the goal
    with pytest.raises(ValueError, match="needs the learned dynamics"):
        nominal_policy(cfg, env.robot, 0, np.random.default_rng(0))
    with pytest.raises(ValueError, match="unknown data policy"):
        nominal_policy(DataConfig(policies=("teleport",)), env.robot, 0, np.random.default_rng(0))


def test_leading_ego_pairs_hold_the_history_one_period_older():
    from sncbf_mj.training.barrier_data import DataConfig, collect_pairs
    cfg = DataConfig(pedestrians=2, episodes=2, episode_seconds=3.0, policies=("goal_seeking",), ego_lead=0)
    sync, _ = collect_pairs(cfg, progress=False)
    lead, _ = collect_pairs(dataclasses.replace(cfg, ego_lead=1), progress=False)
    at = {(w, j): i for i, (w, j) in enumerate(zip(sync.world, sync.pedestrian))}
    checked_older = 0
    assert len(lead) > 20
    for i, (w, j) in enumerate(zip(lead.world, lead.pedestrian)):
        s = at[(w, j)]  # same step, same pedestrian: same ego states and labels
        assert np.array_equal(lead.x[i], sync.x[s]) and np.array_equal(lead.x2[i], sync.x2[s])
        assert lead.unsafe[i] == sync.unsafe[s] and lead.unsafe2[i] == sync.unsafe2[s]
        assert np.array_equal(lead.h2[i], sync.h[s])  # the history observed at x
        if (w - 1, j) in at and sync.episode[at[(w - 1, j)]] == lead.episode[i]:
            assert np.array_equal(lead.h[i], sync.h[at[(w - 1, j)]])  # one period older
            assert not np.array_equal(lead.h[i], lead.h2[i])  # the pedestrians walk
            checked_older += 1
    assert checked_older > 20
    with pytest.raises(ValueError, match="ego_lead"):
        collect_pairs(dataclasses.replace(cfg, ego_lead=2), progress=False)


def test_tiled_landscape_agrees_with_per_point_frames_and_is_unsafe_at_a_pedestrian():
    from sncbf_mj.models.ensemble import load_barrier
    from sncbf_mj.models.landscape import landscape
    model = load_barrier(str(REPO_DIR / "checkpoints" / "sncbf_car_p2.pt"), robot="car")
    env = NavigationEnv(NavConfig(n_pedestrians=4, arena_half_size=4.0))
    obs = env.reset(seed=2)
    for _ in range(8):
        obs, _ = env.step([0.8, 0.1])
    xs, ys, tiled = landscape(model, obs.ego, obs.obstacles_world, 3.0, 31)
    _, _, exact = landscape(model, obs.ego, obs.obstacles_world, 3.0, 31, tile=0.0)
    assert np.mean((tiled > 0) == (exact > 0)) > 0.98
    for p in obs.obstacles_world[:, -1, :2]:  # a robot standing on a pedestrian is unsafe
        if abs(p[0] - obs.ego[0]) < 2.9 and abs(p[1] - obs.ego[1]) < 2.9:
            i, j = np.argmin(np.abs(ys - p[1])), np.argmin(np.abs(xs - p[0]))
            assert tiled[i, j] == 0.0 and exact[i, j] == 0.0


def test_onpolicy_rule_is_checked_by_name():
    from sncbf_mj.controllers.compositions import DEPLOYED, PAPER
    from sncbf_mj.training.trainer import ONPOLICY_RULES
    assert ONPOLICY_RULES["paper"] == PAPER and ONPOLICY_RULES["deployed"] == DEPLOYED
    with pytest.raises(ValueError, match="onpolicy-rule"):
        TrainConfig(onpolicy_rule="greedy")
