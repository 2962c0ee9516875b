"""Each robot's sensing radius, fitted to its top speed and its braking in MuJoCo.

A pedestrian matters to the barrier when the robot could not stop, or steer, before
they meet. The radius is

    r = r_robot + r_pedestrian + d_stop + (v_robot + v_pedestrian) * LOOK_AHEAD

where v_robot is the robot's top speed (the double integrator, which has none, is
measured at the top of the data's cruise range), d_stop the distance it takes to stop
from v_robot with `Robot.stop_action` in MuJoCo, v_pedestrian the crowd's top speed and
LOOK_AHEAD [s] the time a closing pair is watched before braking must begin, rounded
up to 0.1 m. With LOOK_AHEAD = 0.5 s: single integrator 2.1 m, Dubins 2.2 m, car 2.9 m
(the twin's room barriers keep 3.0 m), double integrator, which brakes slowest, 3.5 m.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

LOOK_AHEAD = 0.5
"""[s] time a closing robot-pedestrian pair is watched before the robot must brake."""
TOP_SPEED_CAP = 2.0
"""[m/s] speed at which a robot without a top speed (the double integrator) is measured."""


@dataclass(frozen=True)
class Braking:
    top_speed: float
    """[m/s] speed reached under full forward action (or TOP_SPEED_CAP)."""
    stop_distance: float
    """[m] distance travelled from top_speed to below 0.05 m/s under stop_action."""
    stop_time: float
    """[s] the time it took."""


@lru_cache(maxsize=None)
def measure_braking(robot: str, seconds: float = 4.0) -> Braking:
    """Drive straight at full forward action (at most `seconds`), then brake, in MuJoCo."""
    env = NavigationEnv(NavConfig(robot=robot, n_pedestrians=0, arena_half_size=30.0,
                                  time_limit=1e9))
    obs = env.reset_to(np.array([-25.0, 0.0]), 0.0, np.array([25.0, 0.0]), np.zeros((0, 2)),
                       np.random.default_rng(0))
    action = np.zeros(env.robot.action_dim)
    action[0] = env.robot.action_high[0]
    speed = lambda: float(np.linalg.norm(env.robot.world_velocity(env.data)[:2]))  # noqa: E731
    for _ in range(int(round(seconds / env.config.control_dt))):
        obs = env.step(action)[0]
        if speed() >= TOP_SPEED_CAP:
            break
    top, x0, steps = speed(), env.robot.position(obs.ego).copy(), 0
    while speed() > 0.05 and steps < 100:
        obs = env.step(env.robot.stop_action(obs.ego))[0]
        steps += 1
    dist = float(np.linalg.norm(env.robot.position(obs.ego) - x0))
    return Braking(top, dist, steps * env.config.control_dt)


def fitted_sensing_radius(robot: str, crowd: CrowdConfig = CrowdConfig()) -> float:
    """[m] the sensing radius of the module docstring, rounded up to 0.1 m."""
    from sncbf_mj.robots import make_robot
    b = measure_braking(robot)
    r = (make_robot(robot).radius + crowd.radius + b.stop_distance
         + (b.top_speed + max(crowd.speed_range)) * LOOK_AHEAD)
    return math.ceil(round(r * 10, 6)) / 10
