"""IDM/MOBIL traffic on a ring of road around the ego (the highway scenario's mover).

N traffic vehicles and the ego share a ring of `ring_length` metres of a straight
multi-lane road: positions are kept within ego_x +- ring/2, and a vehicle that falls
more than half a ring behind the ego reappears half a ring ahead (and vice versa). So
the density around the ego is N / ring_length per road, whatever the ego does, where
highway-env's `vehicles_count` only lengthens its road (its density stays put).

Each control period: MOBIL lane decisions (every decision_period per vehicle), IDM
accelerations (movers.idm), then a kinematic update held over the period, with the
lateral motion toward the target lane first-order with time constant `lateral_tau`
(highway-env's lateral controller's TAU_LATERAL) and the heading along the velocity.
Speeds stay in [0, max_speed]: IDM traffic does not reverse.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.movers.idm import (IDMParams, equilibrium_speed, lane_change_decisions,
                                 pairwise_distances, traffic_acceleration, wrap)

MIN_SPACING = 12.0
"""[m] smallest centre spacing of vehicles in one lane at spawn."""


@dataclass(frozen=True)
class TrafficConfig:
    lanes: int = 4
    lane_width: float = 4.0  # [m]
    ring_length: float = 400.0
    """[m] length of road the traffic and the ego share (density = N / this)."""
    speed_range: tuple[float, float] = (21.0, 24.0)
    """[m/s] initial and target speeds of traffic (highway-env: 0.7-0.8 of the 30 m/s limit)."""
    lateral_tau: float = 0.6  # [s]
    max_lateral_speed: float = 3.0  # [m/s]
    max_speed: float = 40.0  # [m/s]
    idm: IDMParams = field(default_factory=IDMParams)

    def __post_init__(self):
        check_int("TrafficConfig.lanes", self.lanes, low=1)
        for name in ("lane_width", "ring_length", "lateral_tau", "max_lateral_speed", "max_speed"):
            check_real(f"TrafficConfig.{name}", getattr(self, name), low=0.0, low_open=True)
        lo, hi = self.speed_range
        if not 0 < lo <= hi <= self.max_speed:
            raise ValueError(f"TrafficConfig.speed_range must be 0 < low <= high <= max_speed "
                             f"({self.max_speed} m/s), got {self.speed_range}")

    def lanes_y(self) -> np.ndarray:
        """(lanes,) lane centre y [m]; lane 0 is the leftmost (largest y), the road is
        centred on y = 0 and x points along it."""
        return ((self.lanes - 1) / 2 - np.arange(self.lanes)) * self.lane_width

    def capacity(self) -> int:
        """Most vehicles (ego included) the ring holds at spawn."""
        return self.lanes * int(self.ring_length // MIN_SPACING)

    def check_count(self, n: int) -> None:
        if n + 1 > self.capacity():
            raise ValueError(
                f"{n} vehicles and the ego do not fit {self.lanes} lanes of a "
                f"{self.ring_length:g} m ring at {MIN_SPACING:g} m spacing (at most "
                f"{self.capacity() - 1}); lower the vehicle count or raise "
                f"TrafficConfig.ring_length")


def spawn(cfg: TrafficConfig, n: int, ego_lane: int, rng: np.random.Generator):
    """Positions (n, 2), lanes (n,), speeds (n,) of n traffic vehicles and the ego's
    speed cap, on the ring around an ego at x = 0 in `ego_lane`: vehicles spread over
    the lanes as evenly as possible, evenly spaced with jitter within each lane, each at
    the lesser of a drawn speed and IDM's equilibrium speed for its lane's spacing."""
    cfg.check_count(n)
    lanes_y, L = cfg.lanes_y(), cfg.ring_length
    counts = np.full(cfg.lanes, (n + 1) // cfg.lanes)
    extra = rng.permutation(cfg.lanes)[:(n + 1) % cfg.lanes]
    counts[extra] += 1
    if counts[ego_lane] == 0:  # the ego's slot must exist in its lane
        donor = int(np.argmax(counts))
        counts[donor] -= 1
        counts[ego_lane] += 1
    xs, lanes = [], []
    for lane, c in enumerate(counts):
        if c == 0:
            continue
        spacing = L / c
        jitter = max(0.0, min(0.3 * spacing, (spacing - MIN_SPACING) / 2))
        x = np.arange(c) * spacing + rng.uniform(-jitter, jitter, c)
        if lane == ego_lane:
            x = x[1:] - x[0]  # the ego takes this lane's first slot, at x = 0
        else:
            x = x + rng.uniform(0, spacing)
        xs.append(wrap(x, L))
        lanes.append(np.full(len(x), lane))
    x, lane = np.concatenate(xs), np.concatenate(lanes)
    spacing_of_lane = L / np.maximum(counts, 1)
    v_draw = rng.uniform(*cfg.speed_range, n)
    v_eq = equilibrium_speed(spacing_of_lane[lane], v_draw, cfg.idm)
    speed = np.minimum(v_draw, v_eq)
    ego_cap = float(equilibrium_speed(np.array(spacing_of_lane[ego_lane]), np.array(30.0), cfg.idm))
    return np.stack([x, lanes_y[lane]], 1), lane, speed, v_draw, ego_cap


class IDMTraffic:
    """The traffic's state and one control period of its motion (see the module docstring).

    Arrays over the N traffic vehicles: position (N, 2), speed (N,), target_speed (N,),
    lane / target_lane (N,) int, timer (N,) [s]."""

    def __init__(self, cfg: TrafficConfig, n: int):
        cfg.check_count(n)
        self.cfg, self.n = cfg, n
        self.lanes_y = cfg.lanes_y()
        self.position = np.zeros((n, 2))
        self.speed = np.zeros(n)
        self.target_speed = np.zeros(n)
        self.lane = np.zeros(n, dtype=np.int64)
        self.target_lane = np.zeros(n, dtype=np.int64)
        self.timer = np.zeros(n)
        self.heading = np.zeros(n)
        self.velocity = np.zeros((n, 2))

    def reset(self, rng: np.random.Generator, ego_lane: int) -> float:
        """Draw a spawn around an ego at x = 0; returns the ego's speed cap [m/s] (IDM's
        equilibrium speed for its lane's spacing)."""
        xy, lane, speed, target, ego_cap = spawn(self.cfg, self.n, ego_lane, rng)
        self.position[:] = xy
        self.speed[:], self.target_speed[:] = speed, target
        self.lane[:], self.target_lane[:] = lane, lane
        self.timer[:] = rng.uniform(0, self.cfg.idm.decision_period, self.n)
        self.heading[:] = 0.0
        self.velocity[:] = np.stack([speed, np.zeros(self.n)], 1)
        return ego_cap

    def closest_lane(self, y: np.ndarray) -> np.ndarray:
        return np.argmin(np.abs(np.asarray(y)[..., None] - self.lanes_y), axis=-1)

    def recycle(self, ego_x: float) -> np.ndarray:
        """Move vehicles more than half a ring from the ego by a whole ring; returns
        the (N,) shift [m] applied to each x (0 for most)."""
        L = self.cfg.ring_length
        rel = self.position[:, 0] - ego_x
        shift = wrap(rel, L) - rel
        self.position[:, 0] += shift
        return shift

    def step(self, dt: float, ego_xy: np.ndarray, ego_speed: float, ego_target_speed: float,
             ego_target_lane: int) -> np.ndarray:
        """(N, 2) [m/s] velocities held over the next `dt` seconds (and the state advanced
        to the period's end, except positions, which the physics moves)."""
        cfg, p, n = self.cfg, self.cfg.idm, self.n
        self.lane[:] = self.closest_lane(self.position[:, 1])
        x = np.append(self.position[:, 0], ego_xy[0])
        y = np.append(self.position[:, 1], ego_xy[1])
        lane = np.append(self.lane, self.closest_lane(ego_xy[1]))
        target_lane = np.append(self.target_lane, ego_target_lane)
        speed = np.append(self.speed, ego_speed)
        target = np.append(self.target_speed, ego_target_speed)
        movers = np.arange(n + 1) < n
        L = cfg.ring_length
        d = pairwise_distances(x, L)
        new_target, timer = lane_change_decisions(
            x, y, lane, target_lane, speed, target, np.append(self.timer, 0.0), self.lanes_y,
            cfg.lane_width, L, p, movers, d)
        self.target_lane[:] = new_target[:n]
        target_lane[:n] = new_target[:n]
        acc = traffic_acceleration(x, y, lane, target_lane, speed, target, self.lanes_y,
                                   cfg.lane_width, L, p, d)[:n]
        self.timer[:] = timer[:n] + dt
        new_speed = np.clip(self.speed + acc * dt, 0.0, cfg.max_speed)
        vx = 0.5 * (self.speed + new_speed)  # exact displacement under constant acc
        lateral_limit = np.minimum(cfg.max_lateral_speed, 0.4 * vx)
        vy = np.clip((self.lanes_y[self.target_lane] - self.position[:, 1]) / cfg.lateral_tau,
                     -lateral_limit, lateral_limit)
        self.speed[:] = new_speed
        self.velocity[:] = np.stack([vx, vy], 1)
        self.heading[:] = np.arctan2(vy, np.maximum(vx, 1e-6))
        return self.velocity.copy()

    # -- save / restore ------------------------------------------------------------
    _FIELDS = ("position", "speed", "target_speed", "lane", "target_lane", "timer", "heading", "velocity")

    def get_state(self) -> dict:
        return {f: getattr(self, f).copy() for f in self._FIELDS}

    def set_state(self, state: dict) -> None:
        for f in self._FIELDS:
            getattr(self, f)[...] = state[f]
