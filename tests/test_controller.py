"""SN-CBF controller, S-PFM and the evaluation counts, on real MuJoCo episodes."""
import dataclasses

import numpy as np
import pytest
import torch

from conftest import barrier_training, place, standing_crowd
from sncbf_mj.controllers.nominal import GoalSeekingController
from sncbf_mj.controllers.sampling_pfm import SamplingPFMController
from sncbf_mj.controllers.barrier_filter import FilterConfig, extrapolate
from sncbf_mj.controllers.base import score_candidates
from sncbf_mj.controllers.planner import PlannerConfig, RepulsionConfig
from sncbf_mj.controllers.sncbf import SNCBFConfig, SNCBFController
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
                           SNCBFConfig(candidates=128), torch.Generator().manual_seed(seed))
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
    ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(), SNCBFConfig(16))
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
    cfg = SNCBFConfig(candidates=64, filter=FilterConfig(tier=rule, margin=0.3, alpha=0.3))
    ctrl = SNCBFController(env.robot, DYNAMICS, BrakingBarrier(margin=0.2), cfg,
                           torch.Generator().manual_seed(0))
    ctrl.reset(obs.ego)
    checked = 0
    for _ in range(40):
        gen_state = ctrl.gen.get_state()
        d = ctrl.decide(obs)
        ctrl.gen.set_state(gen_state)  # replay the same candidates
        acts = ctrl.candidates(obs.ego)
        _, agg = scores(ctrl, obs, acts)
        ctrl.gen.set_state(gen_state)
        ctrl.decide(obs)  # leave the generator where decide leaves it
        pref = ctrl.filter.preferred(obs.ego, obs.obstacles_world, agg) & (agg > 0)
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
    with pytest.raises(ValueError, match="tier must be one of"):
        FilterConfig(tier="bold")


def test_brake_when_infeasible_stops_without_declaring_a_failure():
    env = scene()
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(0.5, 0.0)])
    ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(offset=-100.0),
                           SNCBFConfig(16, FilterConfig(fallback="brake")))
    d = ctrl.decide(obs)
    assert d.feasible and d.n_feasible == 0
    assert np.array_equal(d.action, env.robot.stop_action(obs.ego))
    with pytest.raises(ValueError, match="fallback"):
        FilterConfig(fallback="pray")


def test_escape_when_infeasible_drives_away_from_the_pedestrian():
    """Nothing feasible (B < 0 everywhere): "escape" applies the candidate whose smallest
    B(x') is largest, here the one that opens the distance most, instead of stopping."""
    env = scene()
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(-2.8, 0.0)])  # behind it
    ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(offset=-100.0),
                           SNCBFConfig(64, FilterConfig(fallback="escape")),
                           torch.Generator().manual_seed(0))
    gen_state = ctrl.gen.get_state()
    d = ctrl.decide(obs)
    assert d.feasible and d.n_feasible == 0
    ctrl.gen.set_state(gen_state)
    acts = ctrl.candidates(obs.ego)
    nxt, _ = scores(ctrl, obs, acts)
    gap = torch.linalg.norm(nxt[:, :2] - torch.tensor([-2.8, 0.0]), dim=1)
    assert d.action[0] > 0.0  # forward, away from the pedestrian behind
    chosen = int(torch.argmin(torch.abs(acts - torch.as_tensor(d.action, dtype=torch.float32)).sum(1)))
    assert gap[chosen] >= gap.max() - 1e-5


def pedestrian_ahead_scenes(seed: int, ped_x: float, ped_spread: float, trials: int = 20):
    """(trial, env, obs): the car near x = -0.4, its goal 3 m ahead, one standing
    pedestrian at x = ped_x, lateral offset uniform within +-ped_spread [m]."""
    env = scene()
    rng = np.random.default_rng(seed)
    for trial in range(trials):
        yield trial, env, place(env, start=(rng.uniform(-0.6, -0.2), rng.uniform(-0.3, 0.3)),
                                goal=(3.0, 0.0), peds=[(ped_x, rng.uniform(-ped_spread, ped_spread))],
                                seed=trial)


def ranked_decision(env, obs, trial: int, **planner):
    """One decision of SN-CBF (64 candidates, `BrakingBarrier` with margin 0) with the
    given PlannerConfig settings, candidates seeded by `trial`."""
    ctrl = SNCBFController(env.robot, DYNAMICS, BrakingBarrier(margin=0.0),
                           SNCBFConfig(64, planner=PlannerConfig(**planner)),
                           torch.Generator().manual_seed(trial), control_dt=env.config.control_dt)
    return ctrl.decide(obs)


def scores(ctrl, obs, actions):
    """(next states, aggregated barrier) of candidate actions, as the controller's filter
    scores them."""
    return score_candidates(ctrl.dynamics, ctrl.barrier, obs.ego, obs.obstacles_world, actions,
                            ctrl.filter.sensing_radius, ctrl.filter.b_clip)


def predicted_position(obs, action) -> np.ndarray:
    """(2,) the learned-dynamics prediction of where `action` takes the robot."""
    nxt = DYNAMICS.predict(torch.as_tensor(obs.ego, dtype=torch.float32),
                           torch.as_tensor(action, dtype=torch.float32)[None])[0]
    return nxt[:2].detach().numpy()


def test_safety_weight_trades_progress_for_a_higher_barrier():
    """On the same candidates, ranking by goal distance + w (1 - B_agg) picks a candidate
    with B_agg at least as high and a goal distance at least as large as the nearest-goal
    rule's; near a pedestrian it picks a different, safer one."""
    strictly = 0
    for trial, env, obs in pedestrian_ahead_scenes(seed=0, ped_x=0.5, ped_spread=0.6):
        chosen = {}
        for w in (0.0, 2.0):
            d = ranked_decision(env, obs, trial, safety_weight=w)
            nxt = predicted_position(obs, d.action)
            chosen[w] = (d.barrier, float(np.linalg.norm(nxt - obs.goal)))
        assert chosen[2.0][0] >= chosen[0.0][0] - 1e-6
        assert chosen[2.0][1] >= chosen[0.0][1] - 1e-4
        strictly += chosen[2.0][0] > chosen[0.0][0] + 1e-3
    assert strictly >= 1
    with pytest.raises(ValueError, match="safety_weight"):
        PlannerConfig(safety_weight=-1.0)


def test_repulsion_keeps_the_chosen_candidate_farther_from_a_pedestrian():
    """Adding S-PFM's repulsive potential to the ranking picks, on the same candidates,
    a feasible candidate at least as far from the pedestrian as the nearest-goal rule's,
    and strictly farther in some trials."""
    farther = 0
    for trial, env, obs in pedestrian_ahead_scenes(seed=1, ped_x=0.6, ped_spread=0.5):
        ped = obs.obstacles_world[0, -1, :2]
        gap = {}
        for eta in (0.0, 0.5):
            d = ranked_decision(env, obs, trial, repulsion=RepulsionConfig(eta=eta))
            assert d.feasible and d.barrier > 0
            gap[eta] = float(np.linalg.norm(predicted_position(obs, d.action) - ped))
        assert gap[0.5] >= gap[0.0] - 1e-4
        farther += gap[0.5] > gap[0.0] + 1e-3
    assert farther >= 1
    with pytest.raises(ValueError, match="RepulsionConfig.eta"):
        RepulsionConfig(eta=-0.1)


def test_viability_prefers_candidates_with_a_predicted_way_out():
    """A pedestrian walking at the car: every candidate the viability test passes keeps,
    under some constant continuation, B > 0 against the extrapolated history."""
    h = np.zeros((1, 3, 4))
    h[0, :, 0] = [1.0, 0.9, 0.8]
    h[0, :, 2] = -1.0
    out = extrapolate(h, 0.1)
    assert np.allclose(out[0, :, 0], [0.9, 0.8, 0.7]) and np.allclose(out[0, :, 2], -1.0)
    env = scene()
    obs = place(env, start=(-2.0, 0.0), goal=(3.0, 0.0), peds=[(-0.8, 0.0)])
    with pytest.raises(ValueError, match="control_dt"):
        SNCBFController(env.robot, DYNAMICS, DistanceBarrier(),
                        SNCBFConfig(32, FilterConfig(viability_horizon=0.3)))
    walking = dataclasses.replace(obs, obstacles_world=obs.obstacles_world.copy())
    walking.obstacles_world[:, :, 2] = -1.5  # 1.2 m ahead, walking at the stopped car
    decisions = {}
    for H in (0.0, 0.5):
        ctrl = SNCBFController(env.robot, DYNAMICS, BrakingBarrier(margin=0.2),
                               SNCBFConfig(64, FilterConfig(viability_horizon=H)),
                               torch.Generator().manual_seed(0), control_dt=env.config.control_dt)
        gen_state = ctrl.gen.get_state()
        acts = ctrl.candidates(obs.ego)
        nxt, agg = scores(ctrl, walking, acts)
        if H:
            viable = ctrl.filter.viable(obs.ego, walking.obstacles_world, nxt, ctrl.gen)
            fast = acts[:, 0] > 1.5
            # every candidate is one-step feasible; only some have a predicted way out,
            # and driving on at speed into the walker is not one of them
            assert bool((agg > 0).all()) and 0 < int(viable.sum()) < len(acts)
            assert fast.any() and not viable[fast].any()
        ctrl.gen.set_state(gen_state)
        decisions[H] = ctrl.decide(walking).action
    assert decisions[0.0][0] > 0.0 and decisions[0.5][0] < 0.0  # on toward the goal / back off


def test_goal_lookahead_keeps_the_double_integrator_from_speeding_past_its_goal():
    """With the one-step nearest-goal rule a double integrator keeps accelerating; ranking
    candidates by x' extrapolated 1 s at its one-step velocity brakes it onto the goal (real
    MuJoCo, learned dynamics)."""
    dyn, _ = load_dynamics(REPO_DIR / "checkpoints" / "dynamics_double_integrator.pt",
                           robot="double_integrator")
    peak = {}
    for m in (0.0, 1.0):
        env = NavigationEnv(NavConfig(robot="double_integrator", n_pedestrians=1,
                                      crowd=standing_crowd(), time_limit=8.0))
        obs = place(env, start=(-3.0, -3.0), yaw=0.0, goal=(2.0, -3.0), peds=[(3.5, 3.5)])
        barrier = DistanceBarrier()
        barrier.state_dim = 5
        ctrl = SNCBFController(env.robot, dyn, barrier,
                               SNCBFConfig(128, planner=PlannerConfig(goal_lookahead=m)),
                               torch.Generator().manual_seed(0), control_dt=env.config.control_dt)
        ctrl.reset(obs.ego)
        speeds, reached = [], False
        for _ in range(80):
            obs, info = env.step(ctrl.decide(obs).action)
            speeds.append(float(np.hypot(*obs.ego[3:5])))
            if info.goal_reached:
                reached = True
                break
        peak[m] = (max(speeds), reached)
    assert peak[1.0][1], f"with the look-ahead the robot reaches its goal: {peak}"
    assert peak[1.0][0] < 0.8 * peak[0.0][0], peak


def test_closest_approach_under_constant_velocities():
    """A robot at the origin driving +x at 1 m/s passes a standing obstacle at (2, 1) at
    1 m after 2 s; within 1 s it gets only to (1, 0); an obstacle walking away is
    closest now."""
    from sncbf_mj.controllers.potential import closest_approach
    p, v = torch.zeros(1, 2), torch.tensor([[1.0, 0.0]])
    obstacles = torch.tensor([[2.0, 1.0], [-1.0, 0.0]])
    still_then_away = torch.tensor([[0.0, 0.0], [-1.0, 0.0]])
    d = closest_approach(p, v, obstacles, still_then_away, horizon=3.0)
    assert d.shape == (1, 2)
    assert torch.allclose(d, torch.tensor([[1.0, 1.0]]), atol=1e-6)
    d1 = closest_approach(p, v, obstacles, still_then_away, horizon=1.0)
    assert torch.allclose(d1[0, 0], torch.tensor(2.0).sqrt(), atol=1e-6)


def test_anticipating_repulsion_sees_a_pedestrian_walking_at_the_car():
    """With repulsion_horizon T the ranking's repulsion is taken at the closest approach
    within T: a pedestrian 2.3 m ahead and 0.8 m aside, walking past the car, repels it
    (statically it is outside the 1.5 m influence), a candidate steering into its path
    more; one walking away repels no more than statically."""
    env = scene()
    obs = place(env, start=(-1.0, 0.0), goal=(3.0, 0.0), peds=[(1.2, 0.8)])
    nxt = torch.as_tensor(obs.ego, dtype=torch.float32)[None].repeat(2, 1)
    nxt[1, 1] += 0.1  # one candidate moves 0.1 m toward the pedestrian's path, one stays
    with pytest.raises(ValueError, match="control_dt"):
        SNCBFController(env.robot, DYNAMICS, DistanceBarrier(),
                        SNCBFConfig(32, planner=PlannerConfig(
                            repulsion=RepulsionConfig(eta=0.05, horizon=1.0))))
    with pytest.raises(ValueError, match="needs eta > 0"):
        RepulsionConfig(horizon=1.0)
    with pytest.raises(ValueError, match="RepulsionConfig.influence"):
        RepulsionConfig(eta=0.05, influence=0.0)
    terms = {}
    for T in (0.0, 1.5):
        ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(),
                               SNCBFConfig(32, planner=PlannerConfig(
                                   repulsion=RepulsionConfig(eta=0.05, horizon=T))),
                               control_dt=env.config.control_dt)
        for vx in (-1.5, 1.5):
            last = np.array([[1.2, 0.8, vx, 0.0]])
            terms[T, vx] = ctrl.nominal.repulsion_term(obs.ego, nxt, last).numpy()
    assert np.all(terms[0.0, -1.5] == 0.0)  # 2.3 m centre distance: no static repulsion
    assert np.all(terms[1.5, -1.5] > 0.0)
    assert terms[1.5, -1.5][1] > terms[1.5, -1.5][0]  # driving at it is repelled more
    assert np.all(terms[1.5, 1.5] <= terms[0.0, 1.5] + 1e-9)


def test_repulsion_goal_fade_lets_the_car_approach_a_goal_beside_a_pedestrian():
    """A goal 0.6 m ahead with a pedestrian 0.7 m beyond it: with the repulsion fading
    within 2 m of the goal (every candidate is), the chosen candidate ends no farther
    from the goal than without the fade, and nearer in some trials."""
    env = scene()
    rng = np.random.default_rng(3)
    nearer = 0
    for trial in range(12):
        obs = place(env, start=(-0.4, rng.uniform(-0.1, 0.1)), goal=(0.2, 0.0), peds=[(0.9, 0.0)],
                    seed=trial)
        gap = {}
        for fade in (0.0, 2.0):
            d = ranked_decision(env, obs, trial,
                                repulsion=RepulsionConfig(eta=0.5, goal_fade=fade))
            gap[fade] = float(np.linalg.norm(predicted_position(obs, d.action) - obs.goal))
        assert gap[2.0] <= gap[0.0] + 1e-6
        nearer += gap[2.0] < gap[0.0] - 1e-4
    assert nearer >= 1
    with pytest.raises(ValueError, match="RepulsionConfig.goal_fade"):
        RepulsionConfig(eta=0.05, goal_fade=-1.0)


def test_speed_cap_holds_the_car_near_its_cap_on_an_open_line():
    """PlannerConfig.speed_cap: the nearest-goal ranking speeds the car up to its top speed;
    with a 0.8 m/s cap it ranks over-cap candidates last and the car cruises near the cap
    (real MuJoCo, learned dynamics); a negative cap is an error naming the setting."""
    peak = {}
    for cap in (0.0, 0.8):
        env = NavigationEnv(NavConfig(n_pedestrians=1, crowd=standing_crowd(), time_limit=8.0))
        obs = place(env, start=(-3.0, -3.0), yaw=0.0, goal=(3.0, -3.0), peds=[(3.5, 3.5)])
        ctrl = SNCBFController(env.robot, DYNAMICS, DistanceBarrier(),
                               SNCBFConfig(128, planner=PlannerConfig(speed_cap=cap)),
                               torch.Generator().manual_seed(0), control_dt=env.config.control_dt)
        ctrl.reset(obs.ego)
        speeds = []
        for _ in range(40):
            obs, info = env.step(ctrl.decide(obs).action)
            speeds.append(abs(float(obs.ego[3])))
            if info.goal_reached:
                break
        peak[cap] = max(speeds)
    assert peak[0.0] > 1.5, peak
    assert 0.6 < peak[0.8] < 1.0, peak
    with pytest.raises(ValueError, match="speed_cap"):
        PlannerConfig(speed_cap=-1.0)
