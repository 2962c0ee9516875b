"""The ORCA robot: CrowdNav's "ORCA" row (crowd_sim/envs/policy/orca.py), through pyrvo.

Every step it builds the RVO2 problem CrowdNav's ORCA policy builds: the robot (radius
+ 0.01, maximum speed v_pref) with its preferred velocity toward the goal (the unit
direction, or the offset itself within 1 m), and every observed human (its position
and velocity from the observation's last history row, radius + 0.01, preferred velocity
zero), neighbor_dist 10, max_neighbors 10, time horizons 5; one ORCA step gives the
robot's velocity (its speed capped at v_pref: see OVERSHOOT). It sees what any controller sees (positions and velocities), nothing
of the humans' goals or policy. Velocity-commanded robots only (holonomic, single
integrator): turning a velocity into a car's or a Dubins robot's action would need
their analytic kinematics.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pyrvo

from sncbf_mj.controllers.base import Decision, register_controller
from sncbf_mj.robots.point import Holonomic, SingleIntegrator, polar_from_velocity
from sncbf_mj.scenarios.base import Observation


OVERSHOOT = 0.05
"""RVO2's velocity can exceed the maximum speed a little (float32 rounding, ~1e-5, and
up to ~0.4% measured when its linear program is infeasible and it falls back to
linearProgram3); such a speed is capped to v_pref, and one more than 5% above it is an
error."""


@dataclass(frozen=True)
class OrcaRobotConfig:
    v_pref: float = 1.0
    """[m/s] the robot's preferred and maximum speed (CrowdNav: 1)."""
    neighbor_dist: float = 10.0
    max_neighbors: int = 10
    time_horizon: float = 5.0
    padding: float = 0.01
    """[m] added to every radius inside ORCA (CrowdNav: 0.01)."""


class OrcaRobot:
    def __init__(self, robot, human_radius: float, dt: float,
                 config: OrcaRobotConfig = OrcaRobotConfig()):
        if not isinstance(robot, (Holonomic, SingleIntegrator)):
            raise ValueError(f"the ORCA robot commands a velocity: it drives the holonomic or "
                             f"single-integrator robot, not {robot.name!r}")
        if config.v_pref > robot.action_high[0]:
            raise ValueError(f"OrcaRobotConfig.v_pref={config.v_pref} exceeds the robot's "
                             f"speed bound {robot.action_high[0]}")
        self.robot, self.config, self.dt = robot, config, dt
        self.human_radius = human_radius
        self._sim = None

    def reset(self, state: np.ndarray) -> None:
        self._sim = None

    def _build(self, n: int) -> pyrvo.RVOSimulator:
        c = self.config
        sim = pyrvo.RVOSimulator(self.dt, c.neighbor_dist, c.max_neighbors, c.time_horizon,
                                 c.time_horizon, self.human_radius + c.padding, c.v_pref)
        sim.add_agent((0.0, 0.0))
        sim.set_agent_radius(0, self.robot.radius + c.padding)
        sim.set_agent_max_speed(0, c.v_pref)
        for i in range(n):
            sim.add_agent((100.0 + 3.0 * i, 0.0))
        return sim

    def velocity(self, obs: Observation) -> np.ndarray:
        """(2,) [m/s] ORCA's velocity for the robot."""
        humans = obs.obstacles_world[:, -1]
        if self._sim is None or self._sim.get_num_agents() != len(humans) + 1:
            self._sim = self._build(len(humans))
        sim = self._sim
        xy = self.robot.position(obs.ego)
        sim.set_agent_position(0, (float(xy[0]), float(xy[1])))
        sim.set_agent_velocity(0, (float(obs.ego[3]), float(obs.ego[4])))
        to_goal = obs.goal - xy
        dist = float(np.linalg.norm(to_goal))
        pref = to_goal / dist * self.config.v_pref if dist > 1.0 else to_goal * self.config.v_pref
        sim.set_agent_pref_velocity(0, (float(pref[0]), float(pref[1])))
        for i, (x, y, vx, vy) in enumerate(humans.tolist(), start=1):
            sim.set_agent_position(i, (x, y))
            sim.set_agent_velocity(i, (vx, vy))
            sim.set_agent_pref_velocity(i, (0.0, 0.0))
        sim.do_step()
        return np.array(sim.get_agent_velocity(0).to_tuple(), dtype=float)

    def decide(self, obs: Observation) -> Decision:
        v = self.velocity(obs)
        speed = float(np.hypot(*v))
        if speed > self.config.v_pref * (1 + OVERSHOOT):
            raise RuntimeError(f"ORCA returned a speed {speed} above v_pref {self.config.v_pref}")
        if isinstance(self.robot, Holonomic):
            action = polar_from_velocity(v, self.config.v_pref)
        else:
            action = v * min(1.0, self.config.v_pref / max(speed, 1e-12))
        return Decision(action, True, 1, float("nan"))


@register_controller("orca_robot")
def _make(scenario, *, generator, v_pref: float = OrcaRobotConfig.v_pref) -> OrcaRobot:
    """CrowdNav's ORCA robot (deterministic; the generator is unused)."""
    return OrcaRobot(scenario.robot, scenario.obstacle_radius(), scenario.config.control_dt,
                     OrcaRobotConfig(v_pref=v_pref))
