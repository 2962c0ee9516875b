"""A crowd of pedestrians moved by ORCA (RVO2, through pyrvo).

Each pedestrian walks toward its own goal at its own preferred speed; on reaching it
(within `goal_tolerance`), it draws a new goal by the configured rule (or, with
"fixed" goals, stays). ORCA computes
collision-free velocities among pedestrians once per control period; the physics then
moves the mocap bodies along those velocities every substep.

By default pedestrians do NOT see the robot: ORCA has no agent for it, so pedestrians
walk through the robot's path and avoiding them is the robot's job, as in the paper.
With `sees_robot=True` the robot is an ORCA agent whose velocity is its measured
velocity, and pedestrians avoid it reciprocally.

pyrvo exposes one Python call per agent, so each step costs O(N) small calls; the
loops below are the minimum the binding allows, with no per-step allocations besides
the two output arrays being reused.
"""
from __future__ import annotations

import itertools

from dataclasses import dataclass, field

import numpy as np
import pyrvo

from sncbf_mj.common.validation import check_int, check_real


@dataclass(frozen=True)
class CrowdConfig:
    """ORCA crowd parameters."""

    radius: float = 0.3
    """[m] pedestrian radius (ORCA and collision capsule)."""
    speed_range: tuple[float, float] = (0.5, 1.5)
    """[m/s] preferred speeds are drawn uniformly from this range."""
    neighbor_dist: float = 3.0
    """[m] ORCA neighbour search distance."""
    max_neighbors: int = 10
    time_horizon: float = 2.0
    """[s] ORCA time horizon for other agents."""
    goal_tolerance: float = 0.3
    """[m] distance at which a goal counts as reached and a new one is drawn."""
    sees_robot: bool = False
    """Whether the robot is an ORCA agent that pedestrians avoid."""
    robot_radius: float = 0.3
    """[m] radius of the robot's ORCA agent (only with sees_robot)."""
    goal_margin: float = 0.5
    """[m] goals stay this far inside the arena edge."""
    goals: str = "uniform"
    """How goals are drawn: "uniform" in the arena, or "crossing": each goal is the
    pedestrian's position reflected across the robot's route line (through its start and
    goal), moved along the route by up to `crossing_jitter`, so pedestrians shuttle
    across the robot's route (square-crossing style); where the reflection would leave
    the arena (less `goal_margin`), the goal is drawn uniformly on the line's far side;
    or "fixed" (GOAL_RULES)."""
    crossing_jitter: float = 1.0
    """[m] largest shift along the route of a "crossing" goal."""
    orca_padding: float = 0.0
    """[m] added to the pedestrian radius inside ORCA only (CrowdNav pads by 0.01)."""
    slowdown_distance: float = 0.0
    """[m] within this distance of its goal a pedestrian's preferred speed falls to
    pref_speed * distance / slowdown_distance (CrowdNav: 1 m, at 1 m/s); 0: full speed
    until the last control period, which lands it on the goal."""

    def __post_init__(self):
        check_real("CrowdConfig.radius", self.radius, low=0.0, low_open=True)
        lo, hi = self.speed_range
        check_real("CrowdConfig.speed_range[0]", lo, low=0.0)
        check_real("CrowdConfig.speed_range[1]", hi, low=lo, fix="give (low, high) with low <= high")
        check_real("CrowdConfig.neighbor_dist", self.neighbor_dist, low=0.0, low_open=True)
        check_int("CrowdConfig.max_neighbors", self.max_neighbors, low=1)
        check_real("CrowdConfig.time_horizon", self.time_horizon, low=0.0, low_open=True)
        check_real("CrowdConfig.goal_tolerance", self.goal_tolerance, low=0.0, low_open=True)
        check_real("CrowdConfig.robot_radius", self.robot_radius, low=0.0, low_open=True)
        check_real("CrowdConfig.goal_margin", self.goal_margin, low=0.0)
        check_real("CrowdConfig.crossing_jitter", self.crossing_jitter, low=0.0)
        check_real("CrowdConfig.orca_padding", self.orca_padding, low=0.0)
        check_real("CrowdConfig.slowdown_distance", self.slowdown_distance, low=0.0)
        if self.goals not in GOAL_RULES:
            raise ValueError(f"CrowdConfig.goals={self.goals!r} is not a goal rule; choose "
                             f"one of {GOAL_RULES}")


GOAL_RULES = ("uniform", "crossing", "fixed")
"""'fixed': the scenario sets each pedestrian's one goal (OrcaCrowd.set_goals) and the
pedestrian stays there once it arrives (CrowdNav's humans); until set, goals are the
start positions."""

@dataclass
class CrowdState:
    """Everything needed to restore the crowd exactly."""

    position: np.ndarray  # (N, 2) [m]
    velocity: np.ndarray  # (N, 2) [m/s], the last ORCA velocity
    goal: np.ndarray  # (N, 2) [m]
    pref_speed: np.ndarray  # (N,) [m/s]
    orca_position: np.ndarray  # (N, 2) [m], ORCA's own float32 copy of the positions
    rng_state: dict = field(default_factory=dict)
    route: np.ndarray | None = None  # (2, 2) [m], the robot's route for "crossing" goals


class OrcaCrowd:
    """N pedestrians in a square arena of half side `half_size` [m]."""

    def __init__(self, n: int, half_size: float, dt: float, config: CrowdConfig = CrowdConfig(),
                 walls: bool = False):
        """walls: the arena's edges are ORCA obstacles (a room), so pedestrians keep off them."""
        self.n = n
        self.half_size = half_size
        self.dt = dt
        self.config = config
        c = config
        self._sim = pyrvo.RVOSimulator(dt, c.neighbor_dist, c.max_neighbors, c.time_horizon,
                                       c.time_horizon, c.radius + c.orca_padding,
                                       max(c.speed_range))
        for i in range(n):
            self._sim.add_agent((100.0 + 3.0 * i, 0.0))
        if walls:
            h, t = half_size, 1.0  # each wall a 1 m thick polygon outside the room
            for x0, y0, x1, y1 in ((h, -h - t, h + t, h + t), (-h - t, -h - t, -h, h + t),
                                   (-h - t, h, h + t, h + t), (-h - t, -h - t, h + t, -h)):
                # counter-clockwise vertices: a solid obstacle
                self._sim.add_obstacle([(x0, y0), (x1, y0), (x1, y1), (x0, y1)])
            self._sim.process_obstacles()
        self._robot_agent = None
        if c.sees_robot:
            self._robot_agent = self._sim.add_agent((0.0, 0.0))
            self._sim.set_agent_radius(self._robot_agent, c.robot_radius)
            self._sim.set_agent_max_speed(self._robot_agent, 10.0)
        self.position = np.zeros((n, 2))
        self.velocity = np.zeros((n, 2))
        self.goal = np.zeros((n, 2))
        self.pref_speed = np.zeros(n)
        self._rng: np.random.Generator | None = None
        self.route: np.ndarray | None = None
        """(2, 2) [m] the robot's start and goal; "crossing" goals are drawn across it."""

    # -- episode -------------------------------------------------------------------
    def reset(self, rng: np.random.Generator, position: np.ndarray) -> None:
        """Place pedestrians at `position` (N, 2) at rest and draw goals and speeds."""
        self._rng = rng
        self.position = np.array(position, dtype=float).reshape(self.n, 2)
        self.velocity = np.zeros((self.n, 2))
        lo, hi = self.config.speed_range
        self.pref_speed = rng.uniform(lo, hi, size=self.n)
        self.goal = self._draw_goals(self.n, self.position)
        self._push_to_orca()

    def _draw_goals(self, k: int, position: np.ndarray | None = None) -> np.ndarray:
        """(k, 2) new goals; "crossing" goals start from `position` (k, 2)."""
        h = self.half_size - self.config.goal_margin
        if self.config.goals == "fixed":
            return np.array(position, dtype=float).reshape(k, 2).copy()
        if self.config.goals == "uniform":
            return self._rng.uniform(-h, h, size=(k, 2))
        if self.route is None:
            raise ValueError('CrowdConfig.goals="crossing" needs the robot\'s route: set '
                             "OrcaCrowd.route = (start, goal) before reset")
        a, b = self.route
        u = (b - a) / max(float(np.linalg.norm(b - a)), 1e-9)
        normal = np.array([-u[1], u[0]])
        offset = (position - a) @ normal
        jitter = self._rng.uniform(-self.config.crossing_jitter, self.config.crossing_jitter, k)
        goal = position - 2.0 * offset[:, None] * normal + jitter[:, None] * u  # (k, 2)
        for _ in range(50):  # reflections outside the arena: uniform draws across the line
            bad = np.flatnonzero(np.any(np.abs(goal) > h, axis=1))
            if not len(bad):
                break
            draw = self._rng.uniform(-h, h, size=(len(bad), 2))
            across = np.sign((draw - a) @ normal) != np.sign(offset[bad])
            goal[bad[across]] = draw[across]
        return goal

    def set_goals(self, goal) -> None:
        """(N, 2) [m] each pedestrian's goal (for CrowdConfig.goals "fixed": its only one)."""
        g = np.asarray(goal, dtype=float)
        if g.shape != (self.n, 2) or not np.all(np.isfinite(g)):
            raise ValueError(f"goals must be a finite ({self.n}, 2) array [m], got shape {g.shape}")
        self.goal = g.copy()

    def _push_to_orca(self) -> None:
        sim = self._sim
        for i in range(self.n):
            sim.set_agent_position(i, (self.position[i, 0], self.position[i, 1]))
            sim.set_agent_velocity(i, (self.velocity[i, 0], self.velocity[i, 1]))

    # -- stepping ------------------------------------------------------------------
    def preferred_velocity(self) -> np.ndarray:
        """(N, 2) [m/s]: toward the goal at the preferred speed, slowing to land on it."""
        to_goal = self.goal - self.position
        dist = np.linalg.norm(to_goal, axis=1)
        slow = self.config.slowdown_distance
        speed = np.minimum(self.pref_speed, dist / self.dt) if slow == 0 else \
            self.pref_speed * np.minimum(1.0, dist / slow)
        return to_goal * (speed / np.maximum(dist, 1e-9))[:, None]

    def step(self, robot_xy: np.ndarray | None = None,
             robot_velocity: np.ndarray | None = None) -> np.ndarray:
        """Run ORCA for one control period; returns the (N, 2) velocities [m/s].

        Positions are advanced here by velocity * dt, exactly as the physics moves the
        mocap bodies, so crowd and MuJoCo stay in lockstep.
        """
        reached = np.linalg.norm(self.goal - self.position, axis=1) < self.config.goal_tolerance
        if np.any(reached) and self.config.goals != "fixed":
            self.goal[reached] = self._draw_goals(int(reached.sum()), self.position[reached])
        sim = self._sim
        # map() over Python floats: the cheapest way through a per-agent binding
        list(map(sim.set_agent_pref_velocity, range(self.n), self.preferred_velocity().tolist()))
        if self._robot_agent is not None:
            if robot_xy is None or robot_velocity is None:
                raise ValueError("sees_robot=True needs robot_xy and robot_velocity")
            r = self._robot_agent
            sim.set_agent_position(r, (float(robot_xy[0]), float(robot_xy[1])))
            sim.set_agent_velocity(r, (float(robot_velocity[0]), float(robot_velocity[1])))
            sim.set_agent_pref_velocity(r, (float(robot_velocity[0]), float(robot_velocity[1])))
        sim.do_step()
        vel = map(pyrvo.Vector2.to_tuple, map(sim.get_agent_velocity, range(self.n)))
        self.velocity = np.fromiter(itertools.chain.from_iterable(vel), float,
                                    2 * self.n).reshape(self.n, 2)
        self.position += self.velocity * self.dt
        return self.velocity

    # -- save / restore ------------------------------------------------------------
    def get_state(self) -> CrowdState:
        orca = np.array([(p.x, p.y) for p in map(self._sim.get_agent_position, range(self.n))])
        return CrowdState(self.position.copy(), self.velocity.copy(), self.goal.copy(),
                          self.pref_speed.copy(), orca.reshape(self.n, 2),
                          dict(self._rng.bit_generator.state),
                          None if self.route is None else self.route.copy())

    def set_state(self, state: CrowdState) -> None:
        """Restore exactly: ORCA gets back its own float32 positions, not rounded copies."""
        self.position = state.position.copy()
        self.velocity = state.velocity.copy()
        self.goal = state.goal.copy()
        self.pref_speed = state.pref_speed.copy()
        self._rng.bit_generator.state = dict(state.rng_state)
        self.route = None if state.route is None else state.route.copy()
        sim = self._sim
        for i in range(self.n):
            sim.set_agent_position(i, (state.orca_position[i, 0], state.orca_position[i, 1]))
            sim.set_agent_velocity(i, (self.velocity[i, 0], self.velocity[i, 1]))
