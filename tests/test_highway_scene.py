"""The highway scenario: MuJoCo contacts with traffic (cross-checked with python-fcl),
the meta-actions on the physical car, seeding, save/restore and bad input."""
import fcl
import mujoco
import numpy as np
import pytest

from sncbf_mj.scenarios.highway import HighwayConfig, HighwayEnv
from sncbf_mj.scenarios.meta_actions import BRAKE, IDLE, LANE_LEFT, LANE_RIGHT, driver_action
from sncbf_mj.sim.physics import Physics


def fcl_object(model, data, g):
    size = model.geom_size[g]
    shape = fcl.Box(*(2 * size)) if model.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX else fcl.Sphere(size[0])
    return fcl.CollisionObject(shape, fcl.Transform(data.geom_xmat[g].reshape(3, 3).copy(),
                                                    data.geom_xpos[g].copy()))


def fcl_overlap(env, physics, vehicle):
    m, d = env.model, physics.data
    v = int(physics.index.pedestrian_geoms[vehicle])
    body = [g for g in physics.index.robot_geoms if m.geom_conaffinity[g] & 2]  # geoms that meet traffic
    assert len(body) == 2  # the body box and the cabin
    return any(fcl.collide(fcl_object(m, d, g), fcl_object(m, d, v), fcl.CollisionRequest(),
                           fcl.CollisionResult()) > 0 for g in body)


def test_driving_into_a_stopped_vehicle_registers_a_contact_when_the_geometry_overlaps():
    env = HighwayEnv(HighwayConfig(vehicles=1))
    env.reset(seed=0)
    # one physics step per call, so the poses in data are the contacts' poses
    physics = Physics(env.model, 1, env.model.opt.timestep, env.robot.radius,
                      obstacle_prefix="veh")
    d, r = physics.data, env.robot
    r.set_pose(d, 0.0, 2.0, 0.0)
    r.set_forward_speed(d, 15.0)
    physics.set_pedestrian_xy(np.array([[25.0, 2.3]]))
    mujoco.mj_forward(env.model, d)
    first = None
    for k in range(400):
        state = r.read_state(d)
        r.apply_action(d, driver_action(state, 2.0, 15.0))
        contacts = physics.step(np.zeros((1, 2)), state[:2], float(state[3]))
        overlap = fcl_overlap(env, physics, 0)
        assert bool(contacts) == overlap, k
        if contacts and first is None:
            first = k
            break
    assert first is not None and first > 50  # it drove ~20 m first
    assert contacts[0].pedestrian == 0


def test_same_seed_same_traffic_and_exact_restore():
    actions = [IDLE, LANE_LEFT, IDLE, BRAKE, LANE_RIGHT, IDLE]
    runs = []
    for _ in range(2):
        env = HighwayEnv(HighwayConfig(vehicles=12))
        obs = env.reset(seed=7)
        traj = [obs.obstacles_world.copy()]
        for a in actions[:3]:
            obs, _ = env.step(a)
        saved = env.get_world_state()
        for a in actions[3:]:
            obs, _ = env.step(a)
            traj.append(np.concatenate([obs.obstacles_world.ravel(), obs.ego]))
        env.set_world_state(saved)
        again = []
        for a in actions[3:]:
            obs, _ = env.step(a)
            again.append(np.concatenate([obs.obstacles_world.ravel(), obs.ego]))
        np.testing.assert_array_equal(np.array(traj[1:]), np.array(again))
        runs.append(traj)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a, b)
    other = HighwayEnv(HighwayConfig(vehicles=12)).reset(seed=8).obstacles_world
    assert not np.array_equal(other, runs[0][0])


def test_meta_actions_change_lane_and_stop_at_the_road_edge():
    env = HighwayEnv(HighwayConfig(vehicles=0))
    env.reset(seed=1)
    lane = env.targets.lane
    side = LANE_LEFT if lane > 0 else LANE_RIGHT
    obs, info = env.step(side)
    for _ in range(4):
        obs, info = env.step(IDLE)
    assert info.lane == lane + (-1 if side == LANE_LEFT else 1)
    assert obs.ego[1] == pytest.approx(env.lanes_y[info.lane], abs=0.2)
    assert abs(obs.ego[3] - 25.0) < 0.5 and not info.collision
    while env.targets.lane > 0:
        env.step(LANE_LEFT)
    env.step(LANE_LEFT)  # at the edge: IDLE, as in highway-env
    assert env.targets.lane == 0 and LANE_LEFT not in env.available_actions()


def test_traffic_brakes_for_the_ego_as_for_any_vehicle():
    env = HighwayEnv(HighwayConfig(vehicles=1))
    env.reset(seed=2)
    t = env.traffic
    lane = env.targets.lane
    t.position[0] = [-40.0, env.lanes_y[lane]]
    t.speed[0] = t.target_speed[0] = 30.0
    t.lane[0] = t.target_lane[0] = lane
    t.timer[0] = -1e9  # no overtaking: it has to follow
    env.arrange_traffic()
    for _ in range(20):
        _, info = env.step(IDLE)
        assert not info.collision
    assert t.speed[0] == pytest.approx(info.speed, abs=1.0)  # it settled behind the ego


def test_bad_input_is_refused_with_the_setting_named():
    env = HighwayEnv(HighwayConfig(vehicles=0))
    env.reset(seed=0)
    for bad in (6, -1, 1.5, "IDLE"):
        with pytest.raises(ValueError, match="meta-action"):
            env.step(bad)
    with pytest.raises(ValueError, match="ring_length"):
        HighwayConfig(vehicles=200)


def test_the_highway_is_a_scenario_whose_controllers_are_registered_for_meta_actions():
    from sncbf_mj.controllers import controller_names, make_controller
    from sncbf_mj.scenarios.base import MujocoScenario
    from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv
    env = HighwayEnv(HighwayConfig(vehicles=2))
    assert isinstance(env, MujocoScenario) and env.action_kind == "meta"
    assert {"highway_sncbf", "highway_dqn", "highway_idle"} <= set(controller_names("meta"))
    assert not {"highway_sncbf", "highway_idle"} & set(controller_names("continuous"))
    with pytest.raises(ValueError, match="returns meta actions but this scenario takes continuous"):
        make_controller("highway_idle", NavigationEnv(NavConfig(n_pedestrians=1)))
    with pytest.raises(ValueError, match="returns continuous actions but this scenario takes meta"):
        make_controller("nominal", env)
    with pytest.raises(ValueError, match="needs checkpoints="):
        make_controller("highway_sncbf", env)


def test_the_observation_holds_the_traffic_as_the_simulator_has_it_after_vehicles_wrap():
    """What the DQN's Kinematics features and the SN-CBF read (the observation) is the
    traffic's true latest state, also after vehicles were recycled around the ring."""
    env = HighwayEnv(HighwayConfig(vehicles=12))
    obs = env.reset(seed=4)
    ring = env.config.traffic.ring_length
    x0 = env.traffic.position[:, 0].copy()
    for _ in range(25):
        obs, info = env.step(IDLE)
        assert np.array_equal(obs.obstacles_world[:, -1, :2], env.traffic.position)
        assert np.array_equal(obs.obstacles_world[:, -1, 2:], env.traffic.velocity)
        assert obs.targets == env.targets
        if info.done:
            break
    wrapped = np.abs(env.traffic.position[:, 0] - x0) > ring / 2
    assert wrapped.any(), "no vehicle was recycled; lengthen the episode"
