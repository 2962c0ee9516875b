"""The highway's learners: the gymnasium env DQN trains on, the SN-CBF training
pipeline at a small scale, and the shipped SN-CBF controller against a known hazard."""
import warnings

import pytest
from gymnasium.utils.env_checker import check_env

from sncbf_mj.scenarios.highway import HighwayConfig, HighwayEnv
from sncbf_mj.scenarios.highway_gym import HighwayGymEnv
from sncbf_mj.training.dynamics_fit import FitConfig
from sncbf_mj.training.highway_data import HighwayDataConfig
from sncbf_mj.training.highway_sncbf import HighwayTrainConfig, train_highway_sncbf
from sncbf_mj.training.trainer import TrainConfig


def test_gym_env_passes_the_checker_and_rewards_as_highway_env():
    env = HighwayGymEnv(vehicles=6)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env, skip_render_check=True)
    obs, _ = env.reset(seed=3)
    assert obs.shape == (5, 5) and obs[0, 0] == 1.0
    rewards = []
    for _ in range(5):
        obs, r, term, trunc, info = env.step(3)  # FASTER
        rewards.append(r)
        if term:
            break
    assert all(0.0 <= r <= 1.0 for r in rewards)
    with pytest.raises(ValueError, match="not one of"):
        env.step(5)  # BRAKE is not one of DQN's five


def test_training_pipeline_runs_and_the_hinge_loss_falls():
    cfg = HighwayTrainConfig(data=HighwayDataConfig(episodes=12),
                             train=TrainConfig(epochs=8, steps_per_epoch=20, refine_rounds=1,
                                               refine_epochs=2, refine_candidates=20),
                             fit=FitConfig(epochs=5))
    dyn, barrier, report = train_highway_sncbf(cfg, progress=False)
    curve = [r["total"] for r in report["curve"] if r["phase"] == "initial"]
    assert curve[-1] < 0.5 * curve[0]
    assert report["data"]["collisions"] > 0 and report["quality"]["unsafe_accuracy"] is not None
    assert report["refinement"][0]["checked"] >= 20  # the 20 lowest-B pairs, and pre-contact ones


def slow_vehicle_ahead(env, gap, speed):
    """The ego's lane holds one vehicle `gap` m ahead at `speed` m/s (which it keeps);
    the others are far behind in another lane."""
    env.reset(seed=4)
    lane = env.targets.lane
    t = env.traffic
    t.position[:] = [[gap, env.lanes_y[lane]]] + [[-150.0 - 20 * i, env.lanes_y[(lane + 2) % 4]]
                                                  for i in range(env.n_obstacles - 1)]
    t.speed[:] = t.target_speed[:] = speed
    t.velocity[:] = [[speed, 0.0]]
    t.lane[:] = t.target_lane[:] = env.traffic.closest_lane(t.position[:, 1])
    t.timer[:] = -1e9
    return env.arrange_traffic()




@pytest.mark.parametrize("gap, speed", [(50.0, 16.0), (60.0, 14.0)])
def test_shipped_sncbf_avoids_a_slow_vehicle_that_idle_hits(gap, speed):
    from sncbf_mj.controllers import make_controller
    from experiments.highway import SNCBF_ENSEMBLE  # the deployed draws
    outcomes = {}
    for name, settings in (("highway_idle", {}), ("highway_sncbf", {"checkpoints": SNCBF_ENSEMBLE})):
        env = HighwayEnv(HighwayConfig(vehicles=2))
        ctrl = make_controller(name, env, **settings)
        obs = slow_vehicle_ahead(env, gap, speed)  # closing at 9-11 m/s
        ctrl.reset(obs.ego)
        hit = False
        for _ in range(12):
            obs, info = env.step(ctrl.decide(obs).action)
            hit |= info.collision
            if info.done:
                break
        outcomes[name] = (hit, info.done and not info.collision)
    assert outcomes["highway_idle"][0] and not outcomes["highway_sncbf"][0]
    assert not outcomes["highway_sncbf"][1]  # it did not end the episode some other way (off road)


def test_a_dqn_run_resumes_with_its_replay_buffer_and_curves(tmp_path):
    from dataclasses import replace
    from sncbf_mj.training.highway_dqn import DQNTrainingConfig, train_dqn
    from sncbf_mj.training.resumable import RunState
    cfg = DQNTrainingConfig(vehicles=2, timesteps=40, learning_starts=10, eval_every=40,
                            eval_episodes=1, seed=3)
    first, r1 = train_dqn(cfg, state=RunState(tmp_path), save_every=20)
    assert r1["complete"] and first.replay_buffer.size() == 40 and len(r1["evaluations"]) == 1
    more, r2 = train_dqn(replace(cfg, timesteps=80), state=RunState(tmp_path), save_every=20)
    assert r2["segments"] == 2 and more.num_timesteps == 80
    # the buffer came back with the run: 40 saved transitions plus 40 new ones
    assert more.replay_buffer.size() == 80
    assert [e["timesteps"] for e in r2["evaluations"]] == [40, 80]
    assert r2["curve"][:len(r1["curve"])] == r1["curve"]
    assert all(r["timesteps"] <= 80 for r in r2["curve"])


def test_one_ensemble_class_with_a_named_rule_serves_the_highway_and_the_crowd():
    import torch
    from sncbf_mj.models.ensemble import SNCBFEnsemble
    from sncbf_mj.models.highway_checkpoint import load_highway
    from experiments.highway import SNCBF_ENSEMBLE
    members = [load_highway(p)[1] for p in SNCBF_ENSEMBLE[:3]]
    g = torch.Generator().manual_seed(0)
    x = torch.randn(16, members[0].state_dim, generator=g)
    h = torch.randn(16, members[0].history_len, 4, generator=g)
    each = torch.stack([m(x, h) for m in members])
    assert torch.equal(SNCBFEnsemble(members, rule="min")(x, h), each.min(0).values)
    assert torch.allclose(SNCBFEnsemble(members)(x, h), each.mean(0))
    with pytest.raises(ValueError, match="choose one of"):
        SNCBFEnsemble(members, rule="median")


def test_the_frame_setting_moves_the_barriers_reference_to_the_current_pose():
    """15 m behind a slower vehicle: scored in each candidate's own frame, speeding up is
    refused and braking kept; scored at the current pose (one decision moves the car about
    25 m off it, far outside the training's reference jitter), speeding up is admitted."""
    import numpy as np
    import torch
    from sncbf_mj.controllers import make_controller
    from sncbf_mj.controllers.base import sensed
    from sncbf_mj.models.aggregate import aggregate
    from sncbf_mj.scenarios.meta_actions import BRAKE, FASTER, META_ACTIONS, apply_meta_action
    from experiments.highway import SNCBF_ENSEMBLE
    env = HighwayEnv(HighwayConfig(vehicles=2))
    obs = slow_vehicle_ahead(env, 15.0, 16.0)
    scores = {}
    for frame in ("candidate", "current"):
        ctrl = make_controller("highway_sncbf", env, checkpoints=SNCBF_ENSEMBLE[0], frame=frame)
        scores[frame] = ctrl.decide(obs).candidate_feasible
    assert not scores["candidate"][FASTER] and scores["candidate"][BRAKE]
    assert scores["current"][FASTER]
    x = torch.as_tensor(obs.ego, dtype=torch.float32)
    A, lanes = len(META_ACTIONS), len(env.lanes_y)
    targets = [apply_meta_action(obs.targets, a, lanes, float(obs.ego[3])) for a in range(A)]
    u = np.array([[env.lanes_y[t.lane] - obs.ego[1], t.speed] for t in targets])
    nxt = ctrl.dynamics.predict(x, torch.as_tensor(u, dtype=torch.float32))
    near = sensed(obs.obstacles_world, obs.ego, ctrl.radius)
    assert near.sum() == 1  # the vehicle ahead; the other is far behind
    h = torch.as_tensor(obs.obstacles_world[near], dtype=torch.float32).repeat(A, 1, 1)
    with torch.no_grad():
        by_hand = aggregate(ctrl.barrier(nxt, h, x[:3].expand(A, 3)), ctrl.b_clip).numpy()
    np.testing.assert_array_equal(scores["current"], by_hand > 0)
    with pytest.raises(ValueError, match="frame"):
        make_controller("highway_sncbf", env, checkpoints=SNCBF_ENSEMBLE[0], frame="world")


def test_the_training_command_passes_its_settings_to_the_pipeline_and_refuses_bad_ones(
        monkeypatch, capsys):
    from experiments import train_highway_sncbf as command
    seen = {}

    def capture(cfg):
        seen["cfg"] = cfg
        raise KeyboardInterrupt  # stop before any training

    monkeypatch.setattr(command, "train_highway_sncbf", capture)
    a = command.parse_args(["--sensing-radius", "40", "--traffic-speed-range", "20", "24",
                            "--kappa", "1", "--no-doomed-queries", "--onpolicy-episodes", "7",
                            "--refine-horizon", "1", "--pre-contact", "0", "--seed", "3"])
    with pytest.raises(KeyboardInterrupt):
        command.main(a)
    cfg = seen["cfg"]
    assert (cfg.data.sensing_radius, cfg.data.traffic_speed_range, cfg.loss.kappa) == (40.0, (20.0, 24.0), 1.0)
    assert (cfg.doomed_queries, cfg.onpolicy_episodes, cfg.refine_horizon, cfg.pre_contact,
            cfg.seed) == (False, 7, 1, 0, 3)
    for bad, setting in ((["--traffic-speed-range", "24", "20"], "speed_range"),
                         (["--traffic-speed-range", "20", "80"], "speed_range"),
                         (["--sensing-radius", "0"], "sensing_radius"),
                         (["--kappa", "-1"], "kappa")):
        with pytest.raises(SystemExit) as e:
            command.parse_args(bad)
        assert e.value.code == 2 and setting in capsys.readouterr().err
    from experiments import highway
    with pytest.raises(ValueError, match="--frame"):
        highway.Args(frame="world")
