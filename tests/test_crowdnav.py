"""CrowdNav's benchmark: its case generator, its humans, its robot and its collision test."""
import numpy as np
import pytest

from conftest import place
from sncbf_mj.controllers import make_controller
from sncbf_mj.evaluation.crowdnav_episodes import crowdnav_episode, crowdnav_summary
from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.scenarios.crowdnav import (CROWDNAV_CROWD, ROBOT_GOAL, ROBOT_START, CrowdNavConfig,
                                         CrowdNavEnv, crowdnav_case)
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv


def crowdnav_reference(seed, humans):
    """CrowdNav's generate_circle_crossing_human, as written in crowd_sim/envs/crowd_sim.py,
    on numpy's global legacy generator (radius 0.3, v_pref 1, discomfort 0.2)."""
    np.random.seed(seed)
    agents = [(0.0, -4.0, 0.0, 4.0)]  # px, py, gx, gy of the robot
    out = []
    for _ in range(humans):
        while True:
            angle = np.random.random() * np.pi * 2
            px_noise = (np.random.random() - 0.5) * 1.0
            py_noise = (np.random.random() - 0.5) * 1.0
            px = 4 * np.cos(angle) + px_noise
            py = 4 * np.sin(angle) + py_noise
            collide = False
            for ax, ay, gx, gy in agents:
                min_dist = 0.3 + 0.3 + 0.2
                if np.linalg.norm((px - ax, py - ay)) < min_dist or \
                        np.linalg.norm((px - gx, py - gy)) < min_dist:
                    collide = True
                    break
            if not collide:
                break
        agents.append((px, py, -px, -py))
        out.append((px, py))
    return np.array(out)


@pytest.mark.parametrize("seed,humans", [(1000, 5), (1001, 5), (1250, 10), (1499, 20)])
def test_the_case_generator_is_crowdnavs(seed, humans):
    starts, goals = crowdnav_case(seed, humans)
    np.testing.assert_array_equal(starts, crowdnav_reference(seed, humans))
    np.testing.assert_array_equal(goals, -starts)


def test_test_case_0_is_pinned():
    starts, _ = crowdnav_case(1000, 5)
    np.testing.assert_allclose(starts[0], [-2.66255591, -2.83798529], atol=1e-8)
    np.testing.assert_allclose(starts[4], [-3.43402269, 2.75128819], atol=1e-8)


def test_a_human_slows_within_a_metre_and_stops_on_its_goal():
    env = NavigationEnv(NavConfig(robot="holonomic", n_pedestrians=1, control_dt=0.25,
                                  crowd=CROWDNAV_CROWD))
    place(env, start=(-4.0, -4.0), goal=(-4.0, 4.0), peds=[(0.0, 0.0)])
    env.crowd.set_goals(np.array([[3.0, 0.0]]))
    speeds, dists = [], []
    for _ in range(40):
        dists.append(3.0 - env.crowd.position[0, 0])
        obs, _ = env.step(np.zeros(2))
        speeds.append(np.hypot(*obs.obstacles_world[0, -1, 2:]))
    speeds, dists = np.array(speeds), np.array(dists)
    far = dists > 1.0 + 0.25
    np.testing.assert_allclose(speeds[far], 1.0, atol=1e-4)  # v_pref until the last metre
    near = (dists < 1.0) & (dists > 1e-3)
    np.testing.assert_allclose(speeds[near], dists[near], rtol=1e-3)  # speed = distance
    assert np.all(np.diff(speeds[np.flatnonzero(near)]) < 0)
    assert abs(env.crowd.position[0, 0] - 3.0) < 0.01 and speeds[-1] < 0.01
    np.testing.assert_allclose(env.crowd.goal, [[3.0, 0.0]])  # no new goal


def test_a_robot_driving_into_a_human_collides_by_contact_and_by_crowdnavs_test():
    env = CrowdNavEnv(CrowdNavConfig(humans=1))
    env.reset(seed=1000)
    place(env, start=ROBOT_START, yaw=0.0, goal=ROBOT_GOAL, peds=[(0.0, -2.5)])
    env.crowd.set_goals(np.array([[0.0, -2.5]]))  # it stands where it is
    contact = segment = None
    for step in range(10):
        _, info = env.step(np.array([1.0, np.pi / 2]))  # 1 m/s toward +y
        if info.collision and contact is None:
            contact = step
        if env.segment_collision and segment is None:
            segment = step
        if contact is not None and segment is not None:
            break
    # 0.9 m of free gap at 1 m/s: both fire on the 4th step (0.75-1.0 s)
    assert contact == 3 and segment == 3


def test_episodes_are_scored_both_ways_and_the_orca_robot_is_deterministic():
    env = CrowdNavEnv(CrowdNavConfig(humans=5))
    rows = [crowdnav_episode(env, make_controller("orca_robot", env), s) for s in range(1000, 1008)]
    again = [crowdnav_episode(env, make_controller("orca_robot", env), s) for s in range(1000, 1008)]
    assert rows == again
    for rule in ("contact", "segment"):
        s = crowdnav_summary(rows, rule)
        assert s["success"] + s["collision"] + s["timeout"] + s["control_failure"] == pytest.approx(1.0)
    assert {r["outcome"] for r in rows} <= {"goal", "collision", "timeout"}
    # the goal-seeker drives straight through the crossing: it meets someone every time
    nominal = [crowdnav_episode(env, make_controller("nominal", env), s) for s in range(1000, 1004)]
    assert all(r["outcome"] == "collision" for r in nominal)


def test_the_holonomic_robot_moves_at_its_polar_command():
    env = NavigationEnv(NavConfig(robot="holonomic", n_pedestrians=0, control_dt=0.25))
    place(env, start=(0.0, 0.0), goal=(3.0, 3.0))
    for _ in range(4):
        obs, _ = env.step(np.array([1.0, np.pi / 4]))
    np.testing.assert_allclose(obs.ego[3:5], [np.sqrt(0.5)] * 2, atol=1e-3)
    np.testing.assert_allclose(obs.ego[:2], [np.sqrt(0.5)] * 2, atol=0.02)  # 1 m in 1 s
    with pytest.raises(ValueError, match="out of bounds"):
        env.step(np.array([1.2, 0.0]))  # faster than v_pref


def test_fixed_goals_are_a_crowd_rule_and_bad_ones_are_clear_errors():
    with pytest.raises(ValueError, match="goal rule"):
        CrowdConfig(goals="circle")
    env = CrowdNavEnv(CrowdNavConfig(humans=2))
    env.reset(seed=1000)
    with pytest.raises(ValueError, match=r"\(2, 2\)"):
        env.crowd.set_goals(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="orca_robot|velocity"):
        make_controller("orca_robot", NavigationEnv(NavConfig(robot="car", n_pedestrians=1)))


def test_the_benchmark_command_writes_its_table_with_the_published_rows(tmp_path):
    import json
    from experiments import crowdnav_benchmark as bench
    from sncbf_mj.common.cli import parse_dataclass
    a = parse_dataclass(bench.Args, ["--humans", "5", "--controllers", "orca_robot", "spfm",
                                     "sncbf", "planner_alone", "--cases", "2", "--workers", "1",
                                     "--no-progress", "--root", str(tmp_path)])
    result = bench.main(a)
    table = (tmp_path / "default" / "table.txt").read_text()
    assert "ORCA (published)" in table and "orca_robot" in table and "spfm" in table
    summary = json.loads((tmp_path / "default" / "summary.json").read_text())
    assert summary["summary"]["5"]["orca_robot"]["contact"]["episodes"] == 2
    assert len((tmp_path / "default" / "episodes.csv").read_text().splitlines()) == 1 + 8
    test = summary["paired_tests"][0]  # the barrier's share: sncbf against planner alone
    assert (test["first"], test["second"], test["episodes"]) == ("sncbf", "planner_alone", 2)
    assert "planner_alone" in table and "exact McNemar" in table
    assert result["git"]


def test_the_unicycle_variant_drives_the_case_and_its_goal_seeker_collides():
    env = CrowdNavEnv(CrowdNavConfig(humans=5, robot="unicycle"))
    assert env.robot.radius == 0.3 and env.robot.action_high[0] == 1.0
    row = crowdnav_episode(env, make_controller("nominal", env), 1000)
    assert row["outcome"] == "collision" and row["steps"] > 4


def test_the_benchmark_deploys_another_composition_by_name():
    from experiments import crowdnav_benchmark as bench
    from sncbf_mj.controllers.compositions import DEPLOYED, PAPER, with_overrides
    assert bench.controller_spec("sncbf").settings["config"] == DEPLOYED
    paper = bench.controller_spec("sncbf", composition="paper").settings["config"]
    assert paper == PAPER
    margin = bench.controller_spec("sncbf", '{"filter": {"margin": 0.9}}', "paper").settings["config"]
    assert margin == with_overrides(PAPER, {"filter": {"margin": 0.9}}) != PAPER
    with pytest.raises(ValueError, match="--composition 'fastest'"):
        bench.Args(composition="fastest")


def test_the_benchmark_deploys_other_barriers_in_every_barrier_row():
    from experiments import crowdnav_benchmark as bench
    others = ",".join(str(p) for p in bench.ENSEMBLE[1:])
    for row in ("sncbf", "sncbf_paper", "planner_alone"):
        assert bench.controller_spec(row).settings["barrier"] == str(bench.BARRIER)
        assert bench.controller_spec(row, barrier=others).settings["barrier"] == others
    with pytest.raises(ValueError, match="--barrier: no checkpoint at"):
        bench.controller_spec("sncbf", barrier="checkpoints/none.pt")
