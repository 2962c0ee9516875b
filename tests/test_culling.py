"""Contact culling hides nothing, at any robot speed, and restores see every contact."""
import mujoco
import numpy as np
from hypothesis import given, settings, strategies as st

from conftest import place, standing_crowd
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv


def launch(env, speed, heading, peds):
    """A double integrator at the origin moving at `speed` [m/s] along `heading`."""
    place(env, start=(0.0, 0.0), goal=(9.0, 9.0), peds=peds)
    env.data.qvel[env.robot._qvel] = speed * np.array([np.cos(heading), np.sin(heading)])
    mujoco.mj_forward(env.model, env.data)


def contacts_of(cull, speed, heading, peds, steps=3):
    env = NavigationEnv(NavConfig(robot="double_integrator", n_pedestrians=len(peds),
                                  arena_half_size=15.0, crowd=standing_crowd(),
                                  cull_contacts=cull))
    launch(env, speed, heading, peds)
    out = []
    for _ in range(steps):
        _, info = env.step([0.0, 0.0])
        out.append([(c.pedestrian, c.substep) for c in info.contacts])
    return out


def test_a_31_m_per_s_robot_meets_a_pedestrian_culling_used_to_hide():
    peds = [(2.5, 0.0), (-6.0, 6.0)]  # 2.5 m ahead: reached within one 0.1 s period
    culled, full = contacts_of(True, 31.0, 0.0, peds), contacts_of(False, 31.0, 0.0, peds)
    assert any(full), "the fast robot must reach the pedestrian"
    assert culled == full


@settings(max_examples=25, deadline=None)
@given(st.floats(0.0, 60.0), st.floats(-np.pi, np.pi),
       st.lists(st.tuples(st.floats(-8, 8), st.floats(-8, 8)), min_size=1, max_size=5))
def test_culling_never_hides_a_contact_at_any_speed(speed, heading, peds):
    peds = [p for p in peds if np.hypot(*p) > 0.8]  # not touching at the start
    if not peds:
        return
    assert contacts_of(True, speed, heading, peds) == contacts_of(False, speed, heading, peds)


def test_a_restore_after_a_culled_step_reports_the_contact():
    env = NavigationEnv(NavConfig(n_pedestrians=2, crowd=standing_crowd()))
    place(env, start=(0.0, 0.0), peds=[(1.2, 0.0), (-4.0, 4.0)])
    for _ in range(40):  # drive into pedestrian 0 and keep the state in contact
        _, info = env.step([1.0, 0.0])
        if info.collision:
            break
    assert info.collision and env.touching(0)
    touching = env.get_world_state()
    # elsewhere, a period in which pedestrian 0 is far away and culled
    place(env, start=(-4.0, -4.0), peds=[(4.0, 4.0), (-4.0, 4.0)])
    env.step([0.0, 0.0])
    assert env.model.geom_contype[env.physics.index.pedestrian_geoms[0]] == 0, "culled"
    env.set_world_state(touching)
    assert env.touching(0), "the restored state's contact list includes pedestrian 0"
