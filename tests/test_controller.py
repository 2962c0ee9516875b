"""SN-CBF controller, S-PFM and the evaluation counts, on real MuJoCo episodes."""
import numpy as np
import pytest
import torch

from conftest import barrier_training, place, standing_crowd
from sncbf_mj.controllers.nominal import GoalSeekingController
from sncbf_mj.controllers.sampling_pfm import SamplingPFMController
from sncbf_mj.controllers.sncbf import SNCBFController, SNCBFControllerConfig
from sncbf_mj.models.dynamics_checkpoint import load_dynamics
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
from sncbf_mj.controllers.nominal import NominalController
from sncbf_mj.evaluation.episodes import run_episode, summarise
from sncbf_mj.common.paths import REPO_DIR
from sncbf_mj.models.barrier import SNCBF

DYNAMICS, _ = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_car.pt", robot="car")


class DistanceBarrier(SNCBF):
    """A barrier built for the tests: B = clearance - margin between robot and pedestrian
    discs, evaluated at the candidate's predicted position (frame-free)."""

    def __init__(self, margin=0.35, offset=0.0):
        super().__init__(7, 8, barrier_training())
        self.margin, self.offset = margin, offset

    def encode_ego(self, x, ref):
        return x[..., :2]

    def encode_history(self, h, ref):
        return h[:, -1, :2]

    def head_from(self, ego, hist):
        clearance = torch.linalg.norm(ego - hist, dim=-1) - 0.3 - 0.29
        return clearance - self.margin + self.offset


def scene(time_limit=10.0):
    env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd(), time_limit=time_limit))
    return env


class BrakingBarrier(DistanceBarrier):
    """DistanceBarrier less the braking distance v^2 / (2 * 3 m/s^2) at the forward speed:
    a barrier the car can stay inside (the plain distance barrier is not forward
    invariant at 2 m/s: with some sampling seeds the car cannot stop in time)."""

    def encode_ego(self, x, ref):
        return x[..., [0, 1, 3]]

    def encode_history(self, h, ref):
        return torch.cat([h[:, -1, :2], torch.zeros(len(h), 1)], -1)

    def head_from(self, ego, hist):
        clearance = torch.linalg.norm(ego[..., :2] - hist[..., :2], dim=-1) - 0.3 - 0.29
        v = ego[..., 2] + hist[..., 2]
        return clearance - self.margin - v.clamp_min(0) ** 2 / (2 * 3.0) + self.offset


def drive(ped, seed, steps=100):
    """SN-CBF with the braking barrier from (-2, 0) to (3, 0); the run's trace."""
    env = scene()
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[ped])
    ctrl = SNCBFController(env.robot, DYNAMICS, BrakingBarrier(margin=0.2),
                           SNCBFControllerConfig(candidates=128), torch.Generator().manual_seed(seed))
    ctrl.reset(obs.ego)
    ys, min_d, goal = [], np.inf, False
    for _ in range(steps):
        obs, info = env.step(ctrl.decide(obs).action)
        assert not info.collision, f"seed {seed}: drove into the pedestrian"
        ys.append(obs.ego[1])
        min_d = min(min_d, info.min_distance)
        if info.goal_reached:
            goal = True
            break
    return obs, np.array(ys), min_d, goal


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_controller_steers_around_a_pedestrian_beside_its_line(seed):
    obs, ys, min_d, goal = drive((0.5, 0.5), seed)
    assert goal, "reaches the goal past the pedestrian"
    assert ys.min() < -0.45, "by swerving to the free side"
    assert min_d > 0.4


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_controller_stops_short_of_a_pedestrian_blocking_its_line(seed):
    # the nearest-goal rule has no way around a blocker dead ahead: it must brake to rest
    obs, ys, min_d, goal = drive((0.5, 0.0), seed)
    assert not goal and abs(obs.ego[3]) < 0.05 and obs.ego[0] < 0.5
    assert min_d > 0.2


def test_nominal_controller_drives_into_the_same_pedestrian():
    env = scene()
    place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.0)])
    r = run_episode_from_current(env, NominalController(GoalSeekingController(env.robot)))
    assert r == "collision"


def run_episode_from_current(env, ctrl, steps=80):
    obs = env.observation()
    for _ in range(steps):
        obs, info = env.step(ctrl.decide(obs).action)
        if info.collision:
            return "collision"
    return "none"


def test_no_feasible_action_stops_and_reports_a_failure():
    env = scene()
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.0)])
    ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(offset=-100.0))
    d = ctrl.decide(obs)
    assert not d.feasible and d.n_feasible == 0
    assert np.array_equal(d.action, env.robot.stop_action(obs.ego))


def test_candidates_include_previous_and_stop_actions():
    env = scene()
    obs = place(env, peds=[(3.0, 3.0)])
    ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(), SNCBFControllerConfig(16))
    ctrl.previous = np.array([1.23, -0.1])
    acts = ctrl.candidates(obs.ego).numpy()
    assert acts.shape == (16, 2)
    assert np.allclose(acts[-2], [1.23, -0.1]) and np.allclose(acts[-1], env.robot.stop_action(obs.ego))
    assert np.all(acts >= env.robot.action_low - 1e-6) and np.all(acts <= env.robot.action_high + 1e-6)


def test_episode_outcomes_are_counted():
    results = []
    # collision: the nominal controller with a pedestrian standing on its line
    env = scene()
    env.reset = lambda seed: place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.0)], seed=seed)
    results.append(run_episode(env, NominalController(GoalSeekingController(env.robot)), 0))
    # timeout: too little time to reach a far goal
    env2 = scene(time_limit=0.5)
    env2.reset = lambda seed: place(env2, start=(-3.0, -3.0), goal=(3.0, 3.0), peds=[(3.0, -3.0)], seed=seed)
    results.append(run_episode(env2, NominalController(GoalSeekingController(env2.robot)), 1))
    # control failure: a barrier that forbids everything
    env3 = scene()
    env3.reset = lambda seed: place(env3, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.0)], seed=seed)
    results.append(run_episode(env3, SNCBFController(env3.robot, DYNAMICS, DistanceBarrier(offset=-100.0)), 2))
    # success: the pedestrian far off the line
    env4 = scene()
    env4.reset = lambda seed: place(env4, start=(-2.0, 0.0), goal=(1.0, 0.0), peds=[(3.0, 3.0)], seed=seed)
    results.append(run_episode(env4, NominalController(GoalSeekingController(env4.robot)), 3))
    assert [r.outcome for r in results] == ["collision", "timeout", "control_failure", "goal"]
    s = summarise(results)
    assert (s["collisions"], s["timeouts"], s["control_failures"], s["successes"]) == (1, 1, 1, 1)
    assert s["failure_rate"] == 0.75
    assert np.isnan(results[0].time_to_goal) and results[3].time_to_goal > 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_spfm_drives_around_a_standing_pedestrian_to_the_goal(seed):
    env = scene()
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.0)])
    ctrl = SamplingPFMController(env.robot, DYNAMICS, generator=torch.Generator().manual_seed(seed))
    hit, goal = False, False
    for _ in range(80):
        obs, info = env.step(ctrl.decide(obs).action)
        hit |= info.collision
        if info.goal_reached:
            goal = True
            break
    assert not hit and goal, "past the pedestrian, not standing still before it"


@pytest.mark.parametrize("rule", ["margin", "cbf"])
def test_stricter_rules_choose_from_their_preferred_set_and_fall_back_to_the_paper_test(rule):
    env = scene()
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.4)])
    cfg = SNCBFControllerConfig(candidates=64, rule=rule, margin=0.3, alpha=0.3)
    ctrl = SNCBFController(env.robot, DYNAMICS, BrakingBarrier(margin=0.2), cfg,
                           torch.Generator().manual_seed(0))
    ctrl.reset(obs.ego)
    checked = 0
    for _ in range(40):
        gen_state = ctrl.gen.get_state()
        d = ctrl.decide(obs)
        ctrl.gen.set_state(gen_state)  # replay the same candidates
        acts = ctrl.candidates(obs.ego)
        _, agg = ctrl.scores(obs.ego, obs.obstacles_world, acts)
        ctrl.gen.set_state(gen_state)
        ctrl.decide(obs)  # leave the generator where decide leaves it
        pref = ctrl.preferred(obs.ego, obs.obstacles_world, agg) & (agg > 0)
        if pref.any():
            assert d.feasible and d.barrier >= float(agg[pref].min()) - 1e-6
            if rule == "margin":
                assert d.barrier >= 0.3 - 1e-6
            checked += 1
        else:
            assert d.feasible == bool((agg > 0).any()), "falls back to the paper's test"
        obs, info = env.step(d.action)
        assert not info.collision
    assert checked > 10
    with pytest.raises(ValueError, match="rule must be one of"):
        SNCBFControllerConfig(rule="bold")


def test_brake_when_infeasible_stops_without_declaring_a_failure():
    env = scene()
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.0)])
    ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(offset=-100.0),
                           SNCBFControllerConfig(16, when_infeasible="brake"))
    d = ctrl.decide(obs)
    assert d.feasible and d.n_feasible == 0
    assert np.array_equal(d.action, env.robot.stop_action(obs.ego))
    with pytest.raises(ValueError, match="when_infeasible"):
        SNCBFControllerConfig(when_infeasible="pray")


def test_goal_lookahead_keeps_the_double_integrator_from_speeding_past_its_goal():
    """With the one-step nearest-goal rule a double integrator keeps accelerating; ranking
    candidates by x' + m (x' - x) brakes it onto the goal (real MuJoCo, learned dynamics)."""
    dyn, _ = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_double_integrator.pt",
                           robot="double_integrator")
    peak = {}
    for m in (0.0, 10.0):
        env = NavigationEnv(NavConfig(robot="double_integrator", n_pedestrians=1,
                                      crowd=standing_crowd(), time_limit=8.0))
        obs = place(env, start=(-3.0, -3.0), yaw=0.0, goal=(2.0, -3.0), peds=[(3.5, 3.5)])
        barrier = DistanceBarrier()
        barrier.state_dim = 5
        ctrl = SNCBFController(env.robot, dyn, barrier, SNCBFControllerConfig(128, goal_lookahead=m),
                               torch.Generator().manual_seed(0))
        ctrl.reset(obs.ego)
        speeds, reached = [], False
        for _ in range(80):
            obs, info = env.step(ctrl.decide(obs).action)
            speeds.append(float(np.hypot(*obs.ego[3:5])))
            if info.goal_reached:
                reached = True
                break
        peak[m] = (max(speeds), reached)
    assert peak[10.0][1], f"with the look-ahead the robot reaches its goal: {peak}"
    assert peak[10.0][0] < 0.8 * peak[0.0][0], peak
