"""PPO through stable-baselines3: it learns, its checkpoint travels, and SN-CBF keeps to it."""
import zipfile

import numpy as np
import pytest

from conftest import place, standing_crowd
from sncbf_mj.controllers import make_controller
from sncbf_mj.controllers.base import score_candidates
from sncbf_mj.controllers.planner import ProposalNominal
from sncbf_mj.controllers.ppo_policy import load_ppo
from sncbf_mj.controllers.sncbf import SNCBFConfig, SNCBFController
from sncbf_mj.scenarios.gym_env import GymNavigationEnv
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.scenarios.rl_interface import RLInterface
from sncbf_mj.training.ppo import PPOHyper, PPOTrainingConfig, save_ppo, train_ppo
from test_controller import DYNAMICS, DistanceBarrier

SHORT = dict(robot="single_integrator", arena="room", pedestrians=0, envs=1, subprocess=False,
             warmup_timesteps=0,
             hyper=PPOHyper(n_steps=256, batch_size=64))


def mean_return(model, episodes=6):
    env = GymNavigationEnv(robot="single_integrator", n_pedestrians=0, arena="room")
    norm = model.get_vec_normalize_env()  # the policy sees standardised observations
    returns = []
    for s in range(episodes):
        obs, _ = env.reset(seed=1000 + s)
        done = truncated = False
        total = 0.0
        while not (done or truncated):
            action, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
            obs, r, done, truncated, _ = env.step(action)
            total += r
        returns.append(total)
    return float(np.mean(returns))


def test_a_short_seeded_ppo_run_raises_the_return():
    before, _ = train_ppo(PPOTrainingConfig(timesteps=256, **SHORT))
    after, _ = train_ppo(PPOTrainingConfig(timesteps=4096, **SHORT))
    r0, r1 = mean_return(before), mean_return(after)
    assert r1 > r0 + 5.0, (r0, r1)  # +10 per goal reached: most episodes now reach it


def test_the_checkpoint_carries_its_robot_and_observation(tmp_path):
    cfg = PPOTrainingConfig(timesteps=64, **{**SHORT, "hyper": PPOHyper(n_steps=64, batch_size=32)})
    model, report = train_ppo(cfg)
    path = save_ppo(tmp_path / "p.zip", model, cfg, report)
    loaded, meta = load_ppo(str(path), "single_integrator")
    assert meta["nearest"] == cfg.nearest and meta["history"] == cfg.history
    env = NavigationEnv(NavConfig(robot="single_integrator", n_pedestrians=2))
    obs = env.reset(seed=0)
    ctrl = make_controller("ppo", env, policy=str(path))
    a = ctrl.decide(obs).action
    assert env.robot.check_action(a).shape == (2,)
    with pytest.raises(ValueError, match="drives the 'single_integrator' robot"):
        load_ppo(str(path), "car")
    bare = tmp_path / "bare.zip"
    model.save(bare)
    with pytest.raises(ValueError, match="without sncbf_mj.json"):
        load_ppo(str(bare), "single_integrator")
    assert "sncbf_mj.json" in zipfile.ZipFile(path).namelist()


class FixedPolicy:
    """A nominal policy that always asks for the same normalised action."""

    def __init__(self, robot, normalised):
        self.interface = RLInterface(robot)
        self.value = np.asarray(normalised, dtype=float)

    def normalised_action(self, obs):
        return self.value


def nominal_sncbf(env, normalised, seed=0):
    """SN-CBF's filter (paper tier) over a fixed nominal action; (controller, policy)."""
    import torch
    policy = FixedPolicy(env.robot, normalised)
    nominal = ProposalNominal(env.robot, lambda obs: policy.interface.to_robot_action(
        policy.normalised_action(obs)))
    ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(), SNCBFConfig(candidates=64),
                           torch.Generator().manual_seed(seed), nominal=nominal)
    return ctrl, policy


def scores(ctrl, obs, actions):
    return score_candidates(DYNAMICS, ctrl.barrier, obs.ego, obs.obstacles_world, actions,
                            ctrl.filter.sensing_radius, ctrl.filter.b_clip)


def test_a_feasible_nominal_action_is_applied_unchanged():
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd()))
    obs = place(env, peds=[(-3.0, 3.0)])  # far behind: every action is safe
    ctrl, policy = nominal_sncbf(env, [0.3, -0.2])
    d = ctrl.decide(obs)
    np.testing.assert_array_equal(d.action, policy.interface.to_robot_action([0.3, -0.2]))
    assert d.feasible and d.barrier > 0


@pytest.mark.parametrize("seed", range(4))
def test_an_infeasible_nominal_action_is_never_applied_while_a_feasible_one_exists(seed):
    import torch
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd()))
    obs = place(env, peds=[(1.0, 0.0)])  # just ahead
    ctrl, policy = nominal_sncbf(env, [1.0, 0.0], seed)
    iface = policy.interface
    nominal = iface.to_robot_action([1.0, 0.0])
    # a margin between the clearance after braking and after full speed forward
    pair = torch.as_tensor(np.stack([nominal, env.robot.stop_action(obs.ego)]), dtype=torch.float32)
    nxt = DYNAMICS.predict(torch.as_tensor(obs.ego, dtype=torch.float32).expand(2, -1), pair)
    clearance = torch.linalg.norm(nxt[:, :2] - torch.tensor([1.0, 0.0]), dim=1) - 0.59
    assert clearance[0] < clearance[1] - 0.01, clearance
    ctrl.barrier = DistanceBarrier(margin=float(clearance.mean().detach()))
    _, agg = scores(ctrl, obs, pair)
    assert float(agg[0]) <= 0 < float(agg[1]), "full speed is infeasible, braking is not"
    state = ctrl.gen.get_state()
    d = ctrl.decide(obs)
    assert d.feasible and d.n_feasible > 0 and d.barrier > 0
    assert not np.allclose(d.action, nominal)
    # the same draw again: of the feasible candidates, it applied the nearest to PPO's
    ctrl.gen.set_state(state)
    cands = ctrl.candidates(obs.ego)[1:]  # row 0 held the nominal action
    _, agg = scores(ctrl, obs, cands)
    ok = cands[agg > 0]
    best = ok[np.argmin(np.linalg.norm(iface.to_normalised(ok.double().numpy()) - [1.0, 0.0], axis=1))]
    np.testing.assert_allclose(d.action, best.double().numpy(), atol=1e-6)


def test_monitor_rows_of_both_phases_come_in_wall_time_order(tmp_path):
    from sncbf_mj.training.ppo import read_monitor
    header = "r,l,t,is_success,collision\n"
    (tmp_path / "monitor_main_0.monitor.csv").write_text(
        '#{"t_start": 1100.0, "env_id": null}\n' + header + "5.0,100,2.0,True,False\n")
    (tmp_path / "monitor_warmup_0.monitor.csv").write_text(
        '#{"t_start": 1000.0, "env_id": null}\n' + header + "1.0,50,1.0,False,True\n"
        "2.0,60,30.0,True,False\n")
    rows = read_monitor(tmp_path)
    assert [r["phase"] for r in rows] == ["warmup", "warmup", "main"]
    assert [r["timesteps"] for r in rows] == [50, 110, 210]
    assert rows[0]["t"] == 0.0 and rows[-1]["t"] == 101.0 and rows[-1]["is_success"] is True


def test_behaviour_cloning_fits_a_teachers_actions_and_the_clone_reaches_new_goals():
    from sncbf_mj.evaluation.demonstrations import collect_demonstrations, merge_demonstrations
    from sncbf_mj.evaluation.specs import ControllerSpec, ScenarioSpec
    scenario = ScenarioSpec(robot="single_integrator", pedestrians=0, arena="room")
    parts = [collect_demonstrations(scenario, ControllerSpec("nominal"), seeds)
             for seeds in ([0, 1, 2, 3], [4, 5, 6, 7])]
    demos = merge_demonstrations(parts)
    assert demos["episode"].max() == 7 and len(demos["outcome"]) == 8
    assert np.all(np.abs(demos["action"]) <= 1.0) and len(demos["action"]) == len(demos["goal"])
    cfg = PPOTrainingConfig(timesteps=256, **SHORT, bc_episodes=8, bc_epochs=40,
                            critic_warmup_timesteps=256)
    model, report = train_ppo(cfg, demonstrations=demos)
    losses = report["behaviour_cloning"]["loss_per_epoch"]
    assert losses[-1] < 0.05 * losses[0]  # the mean action came to the teacher's
    assert report["behaviour_cloning"]["teacher_success"] == 1.0
    # after the critic's warm-up (its rollouts leave the fixed statistics alone), the
    # clone drives to goals it was never shown
    env = GymNavigationEnv(robot="single_integrator", n_pedestrians=0, arena="room")
    norm = model.get_vec_normalize_env()
    for seed in (20, 21, 22):
        obs, _ = env.reset(seed=seed)
        done = truncated = False
        while not (done or truncated):
            action, _ = model.predict(norm.normalize_obs(obs), deterministic=True)
            obs, _, done, truncated, info = env.step(action)
        assert info["is_success"], seed
    with pytest.raises(ValueError, match="bc_episodes"):
        train_ppo(PPOTrainingConfig(timesteps=256, **SHORT), demonstrations=demos)
    with pytest.raises(ValueError, match="critic_warmup_timesteps"):
        PPOTrainingConfig(timesteps=512, **SHORT, critic_warmup_timesteps=256)
    with pytest.raises(ValueError, match="warmup_timesteps"):
        PPOTrainingConfig(timesteps=512, **{**SHORT, "warmup_timesteps": 256}, bc_episodes=8)


def test_the_critic_warm_up_leaves_the_cloned_actor_unchanged():
    from sncbf_mj.training.ppo import _actor_parameters, _freeze_actor
    import torch
    model, _ = train_ppo(PPOTrainingConfig(timesteps=256, **SHORT))
    before = [p.detach().clone() for p in _actor_parameters(model)]
    _freeze_actor(model, True)
    model.learn(total_timesteps=512, reset_num_timesteps=False)
    assert all(torch.equal(a, p) for a, p in zip(before, _actor_parameters(model)))
    _freeze_actor(model, False)
    model.learn(total_timesteps=512, reset_num_timesteps=False)
    assert not all(torch.equal(a, p) for a, p in zip(before, _actor_parameters(model)))


def test_sb3_ppo_runs_on_a_subprocess_vec_env_of_two_registered_envs():
    import gymnasium
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv
    venv = make_vec_env(lambda: gymnasium.make("sncbf_mj:sncbf_mj/Navigation-v0", robot="car",
                                               n_pedestrians=3),
                        n_envs=2, seed=0, vec_env_cls=SubprocVecEnv,
                        vec_env_kwargs={"start_method": "forkserver"})
    try:
        model = PPO("MultiInputPolicy", venv, n_steps=250, batch_size=100, n_epochs=1, seed=0,
                    device="cpu")
        model.learn(total_timesteps=1000)
        assert model.num_timesteps == 1000
        episodes = list(model.ep_info_buffer)  # Monitor rows: r, l, t
        # the workers really stepped MuJoCo: 2 x 500 steps hold whole episodes (of at
        # most 250 periods, so at least two), each with a finite return
        assert len(episodes) >= 2 and all(np.isfinite(e["r"]) and 0 < e["l"] <= 250
                                          for e in episodes)
    finally:
        venv.close()


def test_a_resumed_run_carries_on_from_its_saved_state(tmp_path):
    from dataclasses import replace
    from sncbf_mj.training.ppo import read_monitor
    from sncbf_mj.training.resumable import RunState
    cfg = PPOTrainingConfig(timesteps=768, **SHORT)  # 3 rollouts of 256
    first, r1 = train_ppo(cfg, state=RunState(tmp_path / "run"), save_every=256)
    assert r1["complete"] and r1["segments"] == 1
    weights = {k: v.clone() for k, v in first.policy.state_dict().items()}
    seen = first.get_vec_normalize_env().obs_rms["ego"].count
    state = RunState(tmp_path / "run")
    assert state.load()["timesteps"] == 768
    more, r2 = train_ppo(replace(cfg, timesteps=1536), state=state, save_every=256)
    assert r2["segments"] == 2 and r2["complete"] and more.num_timesteps == 1536
    # it carried on: the same statistics, grown; new weights from the saved ones
    assert more.get_vec_normalize_env().obs_rms["ego"].count > seen + 700
    assert any(not torch_equal(weights[k], v) for k, v in more.policy.state_dict().items())
    rows = read_monitor(tmp_path / "run")
    assert {r["phase"] for r in rows} == {"main"} and rows[-1]["timesteps"] <= 1536
    assert sorted({p.name.split("_")[2] for p in (tmp_path / "run").glob("monitor_*")}) == ["0", "1"]


def torch_equal(a, b) -> bool:
    import torch
    return bool(torch.equal(a, b))


def test_a_run_state_forgets_what_was_written_after_its_last_commit(tmp_path):
    from sncbf_mj.training.resumable import RunState, RunStateError
    state = RunState(tmp_path)
    (tmp_path / "log.csv").write_text("header\na\n")
    state.commit({"model.zip": b"one"}, {"step": 1}, ["log.csv"])
    state.commit({"model.zip": b"two"}, {"step": 2}, ["log.csv"])
    # a kill after this: lines and a member version that no commit names
    with open(tmp_path / "log.csv", "a") as f:
        f.write("b\npartial")
    (tmp_path / "model.3.zip").write_bytes(b"three")
    again = RunState(tmp_path)
    assert again.load() == {"step": 2} and again.member("model.zip") == b"two"
    assert (tmp_path / "log.csv").read_text() == "header\na\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["log.csv", "model.2.zip",
                                                          "progress.json"]
    (tmp_path / "model.2.zip").write_bytes(b"tampered")
    with pytest.raises(RunStateError, match="does not match its digest"):
        RunState(tmp_path).load()


def test_the_command_resumes_a_run_and_refuses_to_change_its_settings(tmp_path):
    from experiments import train_ppo
    run = tmp_path / "run"
    common = ["--eval-seeds", "0", "--no-progress", "--out", str(tmp_path / "p.zip")]
    first = train_ppo.main(["--robot", "single_integrator", "--arena", "room", "--pedestrians",
                            "0", "--timesteps", "256", "--warmup-timesteps", "0", "--envs", "1",
                            "--no-subprocess", "--n-steps", "128", "--batch-size", "64",
                            "--run-dir", str(run), *common])
    assert first["complete"] and first["segments"] == 1
    with pytest.raises(ValueError, match="holds a saved run"):  # not silently restarted
        train_ppo.main(["--robot", "single_integrator", "--arena", "room", "--run-dir",
                        str(run), *common])
    with pytest.raises(ValueError, match=r"change them: \['robot'\]"):
        train_ppo.main(["--resume", str(run), "--robot", "car", *common])
    more = train_ppo.main(["--resume", str(run), "--timesteps", "512", *common])
    assert more["segments"] == 2 and more["timesteps"] == 512
    assert more["config"]["robot"] == "single_integrator"
