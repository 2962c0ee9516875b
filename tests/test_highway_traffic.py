"""IDM and MOBIL (movers.idm) against highway-env 1.12's own IDMVehicle, and the ring
traffic (movers.traffic) on its own."""
import numpy as np
import pytest

from sncbf_mj.movers.idm import (IDMParams, equilibrium_speed, lane_change_decisions,
                                 mobil_accepts, traffic_acceleration)
from sncbf_mj.movers.traffic import IDMTraffic, TrafficConfig

# highway-env is a test dependency (requirements.lock), the reference these check against
from highway_env.road.road import Road, RoadNetwork  # noqa: E402
from highway_env.vehicle.behavior import IDMVehicle  # noqa: E402

P = IDMParams()
LANES, W, RING = 4, 4.0, 1.0e5  # a ring far longer than any situation: no wrap
LANES_Y = ((LANES - 1) / 2 - np.arange(LANES)) * W  # ours: lane 0 has the largest y


def situation(rng, n):
    lane = rng.integers(0, LANES, n)
    x = rng.uniform(0, 80, n)
    speed = rng.uniform(0, 35, n)
    target = rng.uniform(15, 30, n)
    return x, lane, speed, target


def their_vehicles(x, lane, speed, target):
    road = Road(network=RoadNetwork.straight_road_network(LANES, speed_limit=30),
                np_random=np.random.default_rng(0))
    vs = [IDMVehicle(road, [float(xi), float(li) * W], 0.0, float(vi), target_speed=float(ti))
          for xi, li, vi, ti in zip(x, lane, speed, target)]
    road.vehicles.extend(vs)
    return road, vs


@pytest.mark.parametrize("n", [2, 3])
def test_idm_acceleration_matches_highway_env(n):
    rng = np.random.default_rng(n)
    checked = 0
    for _ in range(150):
        x, lane, speed, target = situation(rng, n)
        road, vs = their_vehicles(x, lane, speed, target)
        ours = traffic_acceleration(x, LANES_Y[lane], lane, lane, speed, target, LANES_Y, W, RING, P)
        for i, v in enumerate(vs):
            front, rear = road.neighbour_vehicles(v, v.lane_index)
            theirs = np.clip(v.acceleration(v, front, rear), -v.ACC_MAX, v.ACC_MAX)
            assert ours[i] == pytest.approx(theirs, rel=1e-9, abs=1e-9)
            checked += front is not None
    assert checked > 30  # many situations had a leader


@pytest.mark.parametrize("n", [2, 3])
def test_mobil_decision_matches_highway_env(n):
    rng = np.random.default_rng(10 + n)
    accepted = rejected = 0
    for _ in range(200):
        x, lane, speed, target = situation(rng, n)
        road, vs = their_vehicles(x, lane, speed, target)
        for i, v in enumerate(vs):
            for side in (-1, 1):
                if not 0 <= lane[i] + side < LANES:
                    continue
                theirs = v.mobil(("0", "1", int(lane[i] + side)))
                ours = mobil_accepts(np.array([i]), np.array([lane[i] + side]), x, LANES_Y[lane],
                                     lane, speed, target, LANES_Y, W, RING, P)[0]
                assert ours == theirs, (x, lane, speed, target, i, side)
                accepted += theirs
                rejected += not theirs
    assert accepted > 20 and rejected > 20


def test_platoon_reaches_the_idm_equilibrium_gap():
    cfg = TrafficConfig(ring_length=10_000.0)
    traffic = IDMTraffic(cfg, 4)
    traffic.reset(np.random.default_rng(0), ego_lane=3)
    traffic.position[:] = [[0.0, LANES_Y[0]], [-30.0, LANES_Y[0]], [-60.0, LANES_Y[0]], [-90.0, LANES_Y[0]]]
    traffic.lane[:] = traffic.target_lane[:] = 0
    traffic.speed[:] = 20.0
    traffic.target_speed[:] = [20.0, 30.0, 30.0, 30.0]
    traffic.timer[:] = -1e9  # no lane changes: the platoon stays in its lane
    ego = np.array([-5000.0, LANES_Y[3]])
    for _ in range(3000):  # 300 s
        v = traffic.step(0.1, ego, 0.0, 0.0, 3)
        traffic.position += 0.1 * v
    gaps = -np.diff(traffic.position[:, 0])
    d_star = P.jam_distance + 20.0 * P.time_gap
    expected = d_star / np.sqrt(1 - (20.0 / 30.0) ** P.delta)  # 44.65 m
    assert gaps == pytest.approx(expected, abs=0.3)
    assert traffic.speed == pytest.approx(20.0, abs=0.05)
    assert float(equilibrium_speed(np.array(expected), np.array(30.0), P)) == pytest.approx(20.0, abs=1e-3)


def test_mobil_changes_lane_exactly_when_the_gain_clears_the_threshold():
    # vehicle 0 sits behind a slow leader (vehicle 1) in lane 1; lane 0 is empty
    def decide(leader_gap):
        x = np.array([0.0, leader_gap, -500.0])
        lane = np.array([1, 1, 3])
        speed = np.array([25.0, 25.0, 0.0])
        target = np.array([25.0, 25.0, 0.0])
        y = LANES_Y[lane]
        gain = (traffic_acceleration(x, y, np.array([0, 1, 3]), np.array([0, 1, 3]), speed, target, LANES_Y, W, RING, P)[0]
                - traffic_acceleration(x, y, lane, lane, speed, target, LANES_Y, W, RING, P)[0])
        new, _ = lane_change_decisions(x, y, lane, lane, speed, target, np.array([2.0, 2.0, 0.0]),
                                       LANES_Y, W, RING, P, np.array([True, False, False]))
        return gain, new[0]
    gaps = np.linspace(40, 400, 200)
    results = [decide(g) for g in gaps]
    for gain, new in results:
        assert (new != 1) == (gain >= P.min_gain)  # moves iff the gain clears 0.2 m/s^2
    assert any(new != 1 for _, new in results) and any(new == 1 for _, new in results)


def test_density_grows_with_the_count_on_a_fixed_ring():
    cfg = TrafficConfig()
    means = []
    for n in (6, 12, 24, 36):
        t = IDMTraffic(cfg, n)
        within = [np.sum(np.abs(t.position[:, 0]) <= 50) for s in range(20)
                  if t.reset(np.random.default_rng(s), ego_lane=1) is not None]
        means.append(np.mean(within))
    assert np.all(np.diff(means) > 0) and means[-1] > 4 * means[0]


def test_a_count_that_does_not_fit_the_road_is_refused():
    with pytest.raises(ValueError, match="ring_length"):
        IDMTraffic(TrafficConfig(ring_length=100.0), 36)
