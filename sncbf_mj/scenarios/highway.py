"""The highway lane-change scenario (paper Sec. VII, its table): a full-size ego car
among N IDM/MOBIL vehicles on a 4-lane road, one meta-action per second.

    reset(seed | rng)      -> HighwayObservation
    step(meta_action)      -> (HighwayObservation, HighwayStepInfo)   one decision period
    get_world_state() / set_world_state(state)                        exact save/restore

`HighwayEnv` is a `scenarios.base.MujocoScenario` under the same contract as the crowd
scenarios; its actions are meta-action indices (`action_kind = "meta"`), so the
controllers that drive it are those registered for meta-actions.

HighwayObservation is the crowd scenarios' Observation plus the driver's targets:
ego (7,) the car's state, goal (2,) a point 1 km ahead on the target lane (the highway
has no goal; it is there so that every controller sees the same observation type),
obstacles_world (N, k, 4) each vehicle's last k states (x, y, vx, vy), one per decision
period, oldest first, targets (scenarios.meta_actions.Targets) the lane and speed the
ego's driver tracks.

Each decision period is `decision_dt / control_dt` control periods; in each, the
traffic (movers.traffic) picks its velocities, the driver (scenarios.meta_actions)
its low-level action, and MuJoCo runs the substeps. A collision is a MuJoCo contact
between the ego and a vehicle (sim.physics). The episode ends at the first collision,
or after `duration` seconds, or when the ego leaves the road or tips over.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.movers.traffic import IDMTraffic, TrafficConfig
from sncbf_mj.robots.highway_car import HighwayCar
from sncbf_mj.scenarios.base import MujocoScenario, Observation, StepInfo, WorldState, episode_generator
from sncbf_mj.scenarios.meta_actions import (BRAKE, FASTER, IDLE, LANE_LEFT, LANE_RIGHT, SLOWER,
                                             TARGET_SPEEDS, DriverConfig, Targets,
                                             apply_meta_action, check_meta_action, driver_action)
from sncbf_mj.sim.highway_scene import (HighwaySceneSpec, VEHICLE_PREFIX, VEHICLE_WIDTH,
                                        build_highway_scene, vehicle_quat)
from sncbf_mj.sim.physics import Contact, Physics, n_substeps_for

HIGHWAY = "highway"
VEHICLE_COUNTS = (6, 12, 24, 36)
"""The paper's table's vehicle counts."""
EGO_START_SPEED = 25.0  # [m/s] highway-env's ego spawn speed


@dataclass(frozen=True)
class HighwayConfig:
    vehicles: int = 6
    traffic: TrafficConfig = field(default_factory=TrafficConfig)
    control_dt: float = 0.1  # [s] the driver's and the traffic's period
    decision_dt: float = 1.0  # [s] one meta-action (highway-env's policy_frequency 1 Hz)
    timestep: float = 0.01  # [s] physics
    duration: float = 40.0  # [s] highway-env's episode duration
    history_len: int = 3
    """k: decision periods of vehicle history in the observation."""
    driver: DriverConfig = field(default_factory=DriverConfig)
    flip_tilt: float = 0.5  # [rad]
    cull_contacts: bool = True

    def __post_init__(self):
        check_int("HighwayConfig.vehicles", self.vehicles, low=0)
        self.traffic.check_count(self.vehicles)
        check_int("HighwayConfig.history_len", self.history_len, low=1)
        for name in ("control_dt", "decision_dt", "timestep", "duration"):
            check_real(f"HighwayConfig.{name}", getattr(self, name), low=0.0, low_open=True)
        n_substeps_for(self.control_dt, self.timestep)
        n_substeps_for(self.decision_dt, self.control_dt)

    @property
    def periods_per_decision(self) -> int:
        return n_substeps_for(self.decision_dt, self.control_dt)


@dataclass
class HighwayObservation(Observation):
    targets: Targets
    """The lane and speed the ego's driver tracks (its own set points, not the traffic's)."""


@dataclass(kw_only=True)
class HighwayStepInfo(StepInfo):
    """The crowd scenarios' StepInfo (goal_reached always False: the highway has no goal)
    and the road's own outcomes."""

    lane: int
    """The ego's closest lane (0: leftmost)."""
    speed: float
    """[m/s] the ego's forward speed at the period's end."""
    action: int

    @property
    def failure(self) -> bool:
        """A collision, leaving the road or tipping over: the episode ends as a failure."""
        return self.collision or self.off_road or not self.upright

    @property
    def done(self) -> bool:
        return self.failure or self.timeout


class HighwayEnv(MujocoScenario):
    """See the module docstring. `robot` is the ego (robots.highway_car.HighwayCar);
    `traffic` (movers.traffic.IDMTraffic) is its obstacle mover."""

    action_kind = "meta"

    def __init__(self, config: HighwayConfig = HighwayConfig()):
        self.config = cfg = config
        robot = HighwayCar()
        model = build_highway_scene(HighwaySceneSpec(
            cfg.vehicles, cfg.traffic.lanes, cfg.traffic.lane_width, cfg.timestep))
        robot.bind(model)
        physics = Physics(model, cfg.vehicles, cfg.control_dt, robot.radius,
                          cfg.cull_contacts, obstacle_prefix=VEHICLE_PREFIX)
        self.traffic = IDMTraffic(cfg.traffic, cfg.vehicles)
        self._setup(robot, physics, self.traffic, cfg.history_len, cfg.duration, cfg.flip_tilt)
        self.lanes_y = cfg.traffic.lanes_y()
        """(lanes,) [m] each lane centre's y, leftmost first: the road's map."""
        self.targets = Targets(0, EGO_START_SPEED)
        self.period_hook = None
        """Optional callable(env) run after every control period (e.g. a video frame)."""

    @property
    def road_half_width(self) -> float:
        """[m] from the road's centre line to its outer edges."""
        return self.config.traffic.lanes * self.config.traffic.lane_width / 2

    def obstacle_radius(self) -> float:
        """[m] a vehicle's half width (StepInfo.min_distance's proxy; contacts and the
        clearance use the vehicles' boxes)."""
        return VEHICLE_WIDTH / 2

    def _goal_reached(self, state: np.ndarray) -> bool:
        return False

    # -- episode -------------------------------------------------------------------
    def reset(self, seed: int | None = None, rng: np.random.Generator | None = None) -> HighwayObservation:
        """Draw an episode (the same seed, the same traffic): the ego at x = 0 in a
        random lane at 25 m/s (less when IDM's equilibrium speed for its lane's spacing
        is lower), traffic spawned around it on the ring."""
        self._rng = rng = episode_generator(seed, rng)
        cfg = self.config
        lane = int(rng.integers(cfg.traffic.lanes))
        ego_cap = self.traffic.reset(rng, lane)
        m, d = self.model, self.data
        mujoco.mj_resetData(m, d)
        self.physics.uncull()
        self.robot.set_pose(d, 0.0, float(self.lanes_y[lane]), 0.0)
        speed = min(EGO_START_SPEED, ego_cap)
        self.robot.set_forward_speed(d, speed)
        self._place_vehicles()
        mujoco.mj_forward(m, d)
        self.targets = Targets(lane, speed)
        self.time = 0.0
        self.physics.step_count = 0
        self._history[:] = self._vehicle_states()[None]
        return self.observation()

    def arrange_traffic(self) -> HighwayObservation:
        """After env.traffic's state (position, speed, lane, ...) was set by hand, as a
        test or a scripted scene does: move the vehicles' bodies there and restart the
        observation history from it. Returns the observation."""
        self._place_vehicles()
        mujoco.mj_forward(self.model, self.data)
        self._history[:] = self._vehicle_states()[None]
        return self.observation()

    def _place_vehicles(self) -> None:
        mocap = self.physics.index.pedestrian_mocap
        self.data.mocap_pos[mocap, :2] = self.traffic.position
        self.data.mocap_pos[mocap, 2] = 0.0
        self.data.mocap_quat[mocap] = vehicle_quat(self.traffic.heading)

    def _vehicle_states(self) -> np.ndarray:
        return np.concatenate([self.traffic.position, self.traffic.velocity], axis=1)

    def available_actions(self) -> tuple[int, ...]:
        """Meta-actions that change something (highway-env's get_available_actions):
        lane changes where a lane exists, FASTER/SLOWER where a target speed exists,
        IDLE and BRAKE always."""
        t, out = self.targets, [IDLE, BRAKE]
        if t.lane > 0:
            out.append(LANE_LEFT)
        if t.lane < self.config.traffic.lanes - 1:
            out.append(LANE_RIGHT)
        if t.speed < TARGET_SPEEDS[-1] - 1e-9:
            out.append(FASTER)
        if t.speed > TARGET_SPEEDS[0] + 1e-9:
            out.append(SLOWER)
        return tuple(sorted(out))

    def step(self, action) -> tuple[HighwayObservation, HighwayStepInfo]:
        """One decision period under meta-action `action` (0-5, scenarios.meta_actions)."""
        if self._rng is None:
            raise RuntimeError("call reset(seed) before step()")
        a = check_meta_action(action)
        cfg, d, r = self.config, self.data, self.robot
        state = r.read_state(d)
        self.targets = apply_meta_action(self.targets, a, cfg.traffic.lanes, float(state[3]))
        target_y = float(self.lanes_y[self.targets.lane])
        contacts: list[Contact] = []
        mocap = self.physics.index.pedestrian_mocap
        for _ in range(cfg.periods_per_decision):
            state = r.read_state(d)
            shift = self.traffic.recycle(float(state[0]))
            if np.any(shift):
                moved = shift != 0
                d.mocap_pos[mocap[moved], 0] += shift[moved]
                self._history[:, moved, 0] += shift[moved]
            velocity = self.traffic.step(cfg.control_dt, state[:2], float(state[3]),
                                         self.targets.speed, self.targets.lane)
            d.mocap_quat[mocap] = vehicle_quat(self.traffic.heading)
            r.apply_action(d, r.check_action(driver_action(state, target_y, self.targets.speed, cfg.driver)))
            contacts += self.physics.step(velocity, state[:2], float(np.hypot(state[3], state[4])))
            self.traffic.position[:] = self.physics.pedestrian_xy()
            if self.period_hook is not None:
                self.period_hook(self)
            if contacts:
                break
        self.time = float(d.time)
        self._history[:-1] = self._history[1:]
        self._history[-1] = self._vehicle_states()
        state = r.read_state(d)
        if not np.all(np.isfinite(state)):
            raise FloatingPointError(f"physics produced a non-finite ego state {state}")
        tilt = r.tilt(d)
        info = HighwayStepInfo(
            collision=bool(contacts), contacts=contacts,
            colliders=tuple(sorted({c.pedestrian for c in contacts})), goal_reached=False,
            min_distance=self.min_distance(state, self.traffic.position),
            clearance=self.physics.clearance(state[:2]), time=self.time,
            timeout=self.time >= cfg.duration - 1e-9, off_road=abs(state[1]) > self.road_half_width,
            tilt=tilt, upright=tilt <= cfg.flip_tilt,
            lane=int(self.traffic.closest_lane(state[1])), speed=float(state[3]), action=a)
        return self.observation(state), info

    # -- observation ---------------------------------------------------------------
    def observation(self, state: np.ndarray | None = None) -> HighwayObservation:
        state = self.robot.read_state(self.data) if state is None else state
        goal = np.array([state[0] + 1000.0, self.lanes_y[self.targets.lane]])
        world = np.ascontiguousarray(self._history.transpose(1, 0, 2))
        return HighwayObservation(state, goal, world, self.targets)

    # -- save / restore ------------------------------------------------------------
    def get_world_state(self) -> WorldState:
        movers = {"traffic": self.traffic.get_state(), "targets": self.targets}
        return WorldState(self.physics.get_state(), movers, self._history.copy(),
                          np.zeros(2), self.time, self.physics.step_count,
                          dict(self._rng.bit_generator.state))

    def set_world_state(self, s: WorldState) -> None:
        self.physics.set_state(s.physics)
        self.traffic.set_state(s.movers["traffic"])
        self.targets = s.movers["targets"]
        self._history[:] = s.history
        self.time = s.time
        self.physics.step_count = s.step_count
        self._rng.bit_generator.state = dict(s.rng_state)
