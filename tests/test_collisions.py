"""A collision is a MuJoCo contact: timing, identity, cross-check with python-fcl."""
import fcl
import mujoco
import numpy as np

from conftest import place, standing_crowd
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv


def fcl_object(model, data, g):
    t = model.geom_type[g]
    size = model.geom_size[g]
    if t == mujoco.mjtGeom.mjGEOM_BOX:
        shape = fcl.Box(*(2 * size))
    elif t == mujoco.mjtGeom.mjGEOM_CYLINDER:
        shape = fcl.Cylinder(size[0], 2 * size[1])
    elif t == mujoco.mjtGeom.mjGEOM_CAPSULE:
        shape = fcl.Capsule(size[0], 2 * size[1])
    else:
        raise AssertionError(f"unexpected geom type {t}")
    tf = fcl.Transform(data.geom_xmat[g].reshape(3, 3).copy(), data.geom_xpos[g].copy())
    return fcl.CollisionObject(shape, tf)


def fcl_overlap_and_distance(env, ped):
    m, d = env.model, env.data
    pg = int(env.physics.index.pedestrian_geoms[ped])
    hit, dist = False, np.inf
    for g in env.physics.index.robot_geoms:
        a, b = fcl_object(m, d, g), fcl_object(m, d, pg)
        hit |= fcl.collide(a, b, fcl.CollisionRequest(), fcl.CollisionResult()) > 0
        dist = min(dist, fcl.distance(a, b, fcl.DistanceRequest(), fcl.DistanceResult()))
    return hit, dist


def one_substep_env(n_pedestrians, **kw):
    # control_dt == timestep: every step() is a single mj_step, so the poses left in
    # data.geom_xpos are exactly the poses the contacts were computed at.
    return NavigationEnv(NavConfig(n_pedestrians=n_pedestrians, control_dt=0.005,
                                   crowd=standing_crowd(), **kw))


def test_drive_into_standing_pedestrian_collides_when_geometry_first_overlaps():
    env = one_substep_env(2)
    place(env, peds=[(1.5, 0.0), (-3.0, 3.0)])
    first = None
    for step in range(600):
        _, info = env.step([1.0, 0.0])
        hit, dist = fcl_overlap_and_distance(env, 0)
        assert info.collision == hit, f"step {step}: contact={info.collision}, fcl={hit}, d={dist}"
        if info.collision:
            assert info.colliders == (0,), "the pedestrian in front, and only it, is hit"
            first = step
            break
        assert dist > 0
    assert first is not None, "the car never reached the pedestrian"
    # the car front (0.25 m) meets the capsule (0.3 m) after 1.5 - 0.55 = 0.95 m of travel
    assert 0.9 < env.robot.read_state(env.data)[0] + 0.55 < 1.6
    contact = info.contacts[0]
    assert contact.pedestrian == 0 and contact.contact_depth <= 0
    assert np.isclose(contact.time, first * 0.005)


def test_contacts_agree_with_fcl_along_a_grazing_pass():
    env = one_substep_env(1)
    # the car's outer wheel face is at y = -0.145; the capsule edge at y = 0.25 - 0.3
    place(env, peds=[(1.2, 0.25)])
    agree = 0
    for _ in range(500):
        _, info = env.step([1.0, 0.0])
        hit, _ = fcl_overlap_and_distance(env, 0)
        assert info.collision == hit
        agree += hit
    assert agree > 0, "this pass overlaps the pedestrian for a while"


def test_passing_five_centimetres_away_registers_no_collision():
    env = one_substep_env(1)
    half_width = 0.145  # [m] outer face of the wheels
    ped_y = half_width + 0.3 + 0.05
    place(env, peds=[(1.5, ped_y)])
    gaps = []
    for _ in range(700):
        _, info = env.step([1.0, 0.0])
        assert not info.collision
        gaps.append(fcl_overlap_and_distance(env, 0)[1])
    assert env.robot.read_state(env.data)[0] > 2.5, "the car drove past the pedestrian"
    assert 0.03 < min(gaps) < 0.07


def test_pedestrian_floor_and_pedestrian_pedestrian_contacts_never_count():
    env = NavigationEnv(NavConfig(n_pedestrians=3, crowd=standing_crowd()))
    # two pedestrians overlapping each other, all standing on the floor, car far away
    place(env, peds=[(2.0, 2.0), (2.2, 2.0), (-2.0, 2.0)])
    for _ in range(5):
        _, info = env.step([0.0, 0.0])
        assert not info.collision
        ped_geoms = set(env.physics.index.pedestrian_geoms.tolist())
        for g1, g2 in env.data.contact.geom:
            assert g1 not in ped_geoms and g2 not in ped_geoms


def test_collision_bits_let_pedestrians_touch_only_the_robot():
    env = NavigationEnv(NavConfig(n_pedestrians=2))
    m, idx = env.model, env.physics.index
    ped = idx.pedestrian_geoms
    touches = lambda a, b: bool(m.geom_contype[a] & m.geom_conaffinity[b]
                                or m.geom_contype[b] & m.geom_conaffinity[a])
    floor = m.geom("floor").id
    assert touches(ped[0], idx.robot_geoms[0])
    assert not touches(ped[0], ped[1])
    assert not touches(ped[0], floor)
    assert all(touches(g, floor) for g in idx.robot_geoms)


def test_clearance_is_the_geometric_distance_python_fcl_measures():
    env = one_substep_env(2)
    place(env, peds=[(1.5, 0.3), (-3.0, 3.0)])
    seen = []
    for step in range(400):
        _, info = env.step([1.0, 0.1])
        _, d0 = fcl_overlap_and_distance(env, 0)
        _, d1 = fcl_overlap_and_distance(env, 1)
        expect = min(d0, d1, 3.0)
        if expect > 1e-3:  # fcl's distance is 0 (not signed) once they overlap
            assert abs(info.clearance - expect) < 2e-3, f"step {step}: {info.clearance} vs fcl {expect}"
            seen.append(expect)
        if info.collision:
            assert info.clearance <= 1e-3
            break
    assert min(seen) < 0.1 and max(seen) > 0.6, "checked from far away to nearly touching"
