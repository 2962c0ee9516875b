"""IDM car-following and MOBIL lane changes, vectorised over every vehicle of a ring road.

The functions follow highway-env 1.12 (highway_env/vehicle/behavior.py, IDMVehicle) and
are cross-checked against it in tests/test_highway_traffic.py:

    IDM    a = a_c (1 - (max(v, 0) / v0)^delta) - a_c (d* / d)^2    (second term with a leader)
           d* = d0 + v tau + v (v - v_front) / (2 sqrt(a_c b_c))
           d: centre-to-centre distance along the road (highway-env's lane_distance_to), so
           the jam distance d0 = 10 m is 5 m of bumper gap plus one 5 m vehicle length.
    MOBIL  change to a side lane iff the new follower brakes no harder than b_safe and
           the own acceleration gain (plus politeness times the followers') is >= the
           minimum gain; decisions once per `decision_period`; an ongoing change is
           aborted when another vehicle is changing into the same lane just ahead.

Every vehicle (the ego included, as index M-1 in the arrays the mover passes) is a
point (x, y, speed) on a ring of length `ring`: longitudinal distances wrap into
[-ring/2, ring/2). A vehicle is on lane l when |y - y_l| <= lane_width/2 + 1 m, as in
highway-env's `on_lane(margin=1)`, so a vehicle in mid-change counts in both lanes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from sncbf_mj.common.validation import check_real


@dataclass(frozen=True)
class IDMParams:
    """highway-env 1.12's IDMVehicle constants (with its randomize_behavior off)."""

    comfort_acc: float = 3.0  # [m/s^2] COMFORT_ACC_MAX
    comfort_dec: float = 5.0  # [m/s^2] -COMFORT_ACC_MIN
    time_gap: float = 1.5  # [s] TIME_WANTED
    jam_distance: float = 10.0  # [m] DISTANCE_WANTED, centre to centre
    delta: float = 4.0  # DELTA
    acc_max: float = 6.0  # [m/s^2] ACC_MAX, the clip of the applied acceleration
    politeness: float = 0.0  # POLITENESS
    min_gain: float = 0.2  # [m/s^2] LANE_CHANGE_MIN_ACC_GAIN
    max_braking_imposed: float = 2.0  # [m/s^2] LANE_CHANGE_MAX_BRAKING_IMPOSED
    decision_period: float = 1.0  # [s] LANE_CHANGE_DELAY
    speed_limit: float = 30.0  # [m/s] the lanes' limit; target speeds are clipped to it
    lane_margin: float = 1.0  # [m] on_lane's margin beyond half the lane width

    def __post_init__(self):
        for name in ("comfort_acc", "comfort_dec", "time_gap", "jam_distance", "delta",
                     "acc_max", "decision_period", "speed_limit"):
            check_real(f"IDMParams.{name}", getattr(self, name), low=0.0, low_open=True)
        for name in ("politeness", "min_gain", "max_braking_imposed", "lane_margin"):
            check_real(f"IDMParams.{name}", getattr(self, name), low=0.0)


def not_zero(x: np.ndarray, eps: float = 1e-2) -> np.ndarray:
    """highway_env.utils.not_zero, elementwise: |x| >= eps keeping its sign (0 -> +eps)."""
    x = np.asarray(x, dtype=float)
    return np.where(np.abs(x) > eps, x, np.where(x >= 0, eps, -eps))


def idm_acceleration(speed, target_speed, front_distance, front_speed, p: IDMParams) -> np.ndarray:
    """(...,) IDM acceleration [m/s^2] (unclipped). front_distance [m] centre to centre;
    NaN where there is no leader (free road)."""
    speed = np.asarray(speed, dtype=float)
    v0 = np.clip(target_speed, 0.0, p.speed_limit)
    acc = p.comfort_acc * (1.0 - np.power(np.maximum(speed, 0.0) / np.abs(not_zero(v0)), p.delta))
    has = ~np.isnan(front_distance)
    d = np.where(has, front_distance, 1.0)
    gap = desired_gap(speed, np.where(has, front_speed, speed), p)
    return acc - np.where(has, p.comfort_acc * np.power(gap / not_zero(d), 2), 0.0)


def desired_gap(speed, front_speed, p: IDMParams) -> np.ndarray:
    """(...,) d* [m]: jam distance + time gap + the braking term."""
    ab = p.comfort_acc * p.comfort_dec
    return p.jam_distance + speed * p.time_gap + speed * (speed - front_speed) / (2 * np.sqrt(ab))


def wrap(dx: np.ndarray, ring: float) -> np.ndarray:
    """Longitudinal differences wrapped into [-ring/2, ring/2) [m]."""
    return np.mod(dx + ring / 2, ring) - ring / 2


@dataclass
class Neighbours:
    """Leader and follower of each vehicle on a queried lane (index -1: none)."""

    front: np.ndarray  # (M,) int
    front_distance: np.ndarray  # (M,) [m], NaN without a leader
    rear: np.ndarray  # (M,) int
    rear_distance: np.ndarray  # (M,) [m] (negative), NaN without a follower


def neighbours(x: np.ndarray, y: np.ndarray, lane: np.ndarray, lanes_y: np.ndarray,
               lane_width: float, ring: float, p: IDMParams,
               d: np.ndarray | None = None) -> Neighbours:
    """Leader and follower of every vehicle i on lane `lane[i]` (highway-env's
    road.neighbour_vehicles): among the others on that lane, the nearest at d >= 0 ahead
    and the nearest at d < 0 behind, d = wrap(x_j - x_i). `d` (M, M), when given, is
    that matrix already computed (pairwise_distances)."""
    d = pairwise_distances(x, ring) if d is None else d
    on_lane = np.abs(y[:, None] - lanes_y[None, :]) <= lane_width / 2 + p.lane_margin  # (M, lanes)
    on = on_lane[:, lane].T  # on[i, j]: vehicle j is on lane[i]
    np.fill_diagonal(on, False)
    ahead = np.where(on & (d >= 0), d, np.inf)
    behind = np.where(on & (d < 0), d, -np.inf)
    front, rear = np.argmin(ahead, axis=1), np.argmax(behind, axis=1)
    rows = np.arange(len(x))
    fd, rd = ahead[rows, front], behind[rows, rear]
    has_f, has_r = np.isfinite(fd), np.isfinite(rd)
    return Neighbours(np.where(has_f, front, -1), np.where(has_f, fd, np.nan),
                      np.where(has_r, rear, -1), np.where(has_r, rd, np.nan))


def pairwise_distances(x: np.ndarray, ring: float) -> np.ndarray:
    """(M, M) d[i, j] = wrap(x_j - x_i) [m]."""
    return wrap(x[None, :] - x[:, None], ring)


def _acc_behind(follower: np.ndarray, leader: np.ndarray, x, speed, target, ring, p) -> np.ndarray:
    """IDM acceleration of vehicle `follower[i]` behind `leader[i]` (either may be -1:
    no follower gives 0, as highway-env's acceleration(None); no leader, the free road)."""
    f = np.maximum(follower, 0)
    has_l = leader >= 0
    lead = np.maximum(leader, 0)
    dist = np.where(has_l, wrap(x[lead] - x[f], ring), np.nan)
    acc = idm_acceleration(speed[f], target[f], dist, speed[lead], p)
    return np.where(follower >= 0, acc, 0.0)


def mobil_accepts(i: np.ndarray, new_lane: np.ndarray, x, y, lane, speed, target, lanes_y,
                  lane_width, ring, p: IDMParams, d: np.ndarray | None = None) -> np.ndarray:
    """(len(i),) bool: whether MOBIL recommends vehicle i[k] to move to new_lane[k]
    (highway-env's IDMVehicle.mobil, without routes)."""
    query = lane.copy()
    query[i] = new_lane
    d = pairwise_distances(x, ring) if d is None else d
    new = neighbours(x, y, query, lanes_y, lane_width, ring, p, d)
    old = neighbours(x, y, lane, lanes_y, lane_width, ring, p, d)
    np_, nf = new.front[i], new.rear[i]
    op, of = old.front[i], old.rear[i]
    # the six (follower, leader) pairs of the MOBIL criterion, in one vectorised call
    acc = _acc_behind(np.concatenate([nf, nf, i, i, of, of]),
                      np.concatenate([np_, i, np_, op, i, op]), x, speed, target, ring, p)
    (new_following_a, new_following_pred_a, self_pred_a, self_a, old_following_a,
     old_following_pred_a) = acc.reshape(6, len(i))
    safe = new_following_pred_a >= -p.max_braking_imposed
    gain = self_pred_a - self_a + p.politeness * (
        new_following_pred_a - new_following_a + old_following_pred_a - old_following_a)
    return safe & (gain >= p.min_gain)


def traffic_acceleration(x, y, lane, target_lane, speed, target, lanes_y, lane_width,
                         ring, p: IDMParams, d: np.ndarray | None = None) -> np.ndarray:
    """(M,) applied IDM acceleration: behind the leader in the current lane and, while
    changing lanes, the smaller of that and the target lane's; clipped to +-acc_max."""
    rows = np.arange(len(x))
    d = pairwise_distances(x, ring) if d is None else d
    cur = neighbours(x, y, lane, lanes_y, lane_width, ring, p, d)
    a = _acc_behind(rows, cur.front, x, speed, target, ring, p)
    changing = lane != target_lane
    if changing.any():
        tgt = neighbours(x, y, target_lane, lanes_y, lane_width, ring, p, d)
        a = np.where(changing, np.minimum(a, _acc_behind(rows, tgt.front, x, speed, target, ring, p)), a)
    return np.clip(a, -p.acc_max, p.acc_max)


def lane_change_decisions(x, y, lane, target_lane, speed, target, timer, lanes_y, lane_width,
                          ring, p: IDMParams, movers: np.ndarray,
                          d: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """(new target lanes (M,), new timers (M,)) after highway-env's change_lane_policy for
    the vehicles in `movers` (bool (M,): the traffic, not the ego).

    Ongoing changes may be aborted; otherwise a vehicle whose timer exceeds the decision
    period resets it and asks MOBIL about the left lane, then the right (the last
    accepted wins), if it moves at 1 m/s or more."""
    target_lane, timer = target_lane.copy(), timer.copy()
    n_lanes = len(lanes_y)
    changing = movers & (lane != target_lane)
    d = pairwise_distances(x, ring) if d is None else d
    if changing.any():
        gap = desired_gap(speed[:, None], speed[None, :], p)
        rival = ((lane[None, :] != target_lane[:, None]) & (target_lane[None, :] == target_lane[:, None])
                 & movers[None, :] & (0 < d) & (d < gap))
        np.fill_diagonal(rival, False)
        abort = changing & rival.any(axis=1)
        target_lane[abort] = lane[abort]
    due = movers & (lane == target_lane) & (timer > p.decision_period)
    timer[due] = 0.0
    for side in (-1, +1):
        cand = np.flatnonzero(due & (np.abs(speed) >= 1.0)
                              & (lane + side >= 0) & (lane + side < n_lanes))
        if len(cand):
            ok = mobil_accepts(cand, lane[cand] + side, x, y, lane, speed, target, lanes_y,
                               lane_width, ring, p, d)
            target_lane[cand[ok]] = lane[cand[ok]] + side
    return target_lane, timer


def equilibrium_speed(spacing: np.ndarray, v0: np.ndarray, p: IDMParams) -> np.ndarray:
    """(...,) the speed [m/s] at which IDM holds a platoon at centre spacing `spacing`
    [m] (equal speeds, a = 0): 1 - (v/v0)^delta = ((d0 + v tau) / spacing)^2, bisected."""
    lo, hi = np.zeros_like(spacing, dtype=float), np.asarray(v0, dtype=float) * np.ones_like(spacing)
    for _ in range(60):
        v = 0.5 * (lo + hi)
        f = 1 - (v / v0) ** p.delta - ((p.jam_distance + v * p.time_gap) / spacing) ** 2
        lo, hi = np.where(f > 0, v, lo), np.where(f > 0, hi, v)
    return 0.5 * (lo + hi)
