"""CrowdNav's invisible-robot test (Chen et al. 2019, vita-epfl/CrowdNav), exactly.

    env = CrowdNavEnv(CrowdNavConfig(humans=5))
    obs = env.reset(seed=1000 + i)        # CrowdNav's test case i (i = 0 .. 499)

What CrowdNav does (crowd_sim/envs/crowd_sim.py, policy/orca.py, configs/env.config),
and how it is reproduced here:
- **Cases.** The robot starts at (0, -4), heading +y, with its goal at (0, 4). Each of
  the humans is drawn by "circle crossing" after seeding numpy's legacy generator with
  the case seed (1000 + i for test case i): an angle a = 2 pi U, a start
  4 (cos a, sin a) + ((U - 0.5) v_pref, (U - 0.5) v_pref), redrawn while it lies within
  0.8 m (two radii + the 0.2 m discomfort distance) of the robot's start or goal or of an
  earlier human's start or goal; its goal is the negated start. `crowdnav_case` draws
  from a Generator on the same legacy-seeded MT19937 stream, so the values are
  CrowdNav's own (tested against numpy.random.RandomState).
- **Humans.** ORCA with neighbor_dist 10, max_neighbors 10, time horizon 5, radius 0.3
  padded to 0.31 inside ORCA, preferred and maximum speed 1 m/s, the preferred speed
  equal to the distance to the goal within 1 m of it; a human keeps its goal and stays
  there (`CROWDNAV_CROWD`). The robot is invisible to them.
- **Robot.** Radius 0.3 m, v_pref 1 m/s, holonomic (`robots.point.Holonomic`) or, as
  CrowdNav's variant, a unicycle (`robots.dubins.Unicycle`, a differential drive).
- **Episode.** 0.25 s steps; the time limit of 25 s is effectively 24 s (CrowdNav checks
  `time >= limit - 1` before anything else), so here `time_limit` is 24 s and the step
  that ends at 24 s still counts its collision or goal, as CrowdNav's 96th step does.
  Success is the robot within 0.3 m of its goal at the end of a step.
- **Collisions** are MuJoCo contacts, as everywhere here. CrowdNav's own geometric test
  is computed beside them every step (`segment_collision`): the distance from the robot
  to the segment the human sweeps relative to it over the step (the human's current
  velocity minus the robot's commanded velocity) is below the two radii.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.movers.orca import CrowdConfig
from sncbf_mj.robots.point import Holonomic, velocity_from_polar
from sncbf_mj.scenarios.base import Observation, StepInfo
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv

CROWDNAV_CROWD = CrowdConfig(radius=0.3, speed_range=(1.0, 1.0), neighbor_dist=10.0,
                             max_neighbors=10, time_horizon=5.0, goal_tolerance=0.3,
                             goals="fixed", orca_padding=0.01, slowdown_distance=1.0)
"""CrowdNav's humans (configs/env.config [humans], policy/orca.py)."""
ROBOT_RADIUS = 0.3
"""[m] CrowdNav's robot radius (its goal tolerance too)."""
ROBOT_START = np.array([0.0, -4.0])
ROBOT_GOAL = np.array([0.0, 4.0])
TEST_SEEDS = tuple(range(1000, 1500))
"""CrowdNav's 500 test cases: case i is drawn after seeding numpy with 1000 + i."""
VAL_SEEDS = tuple(range(0, 100))
"""CrowdNav's 100 validation cases (seeds 0-99): where choices are made."""
TRAIN_SEED_START = 2000
"""Seeds for training in this scene start here (never CrowdNav's test seeds)."""
CROWDNAV = "crowdnav"
"""The scene's name where a training or evaluation setting names a scene (an arena)."""


class CrowdNavArena:
    """CrowdNav's scene as a registered arena (scenarios.arenas): `make_env` builds a
    CrowdNavEnv; of NavConfig's settings it takes history_len and time_limit."""

    SETTINGS = ("history_len", "time_limit")
    test_pedestrians = 20
    """Humans in the deployed test of a barrier trained here: the benchmark's densest
    count (the 4 m circle holds about 23)."""

    def make_env(self, robot: str, n_pedestrians: int, pedestrians_see_robot: bool = False,
                 **overrides) -> "CrowdNavEnv":
        unknown = sorted(set(overrides) - set(self.SETTINGS))
        if unknown or pedestrians_see_robot:
            raise ValueError(f"CrowdNav's scene takes only {list(self.SETTINGS)} (its humans "
                             "never see the robot); got "
                             f"{unknown or ['pedestrians_see_robot']}")
        return CrowdNavEnv(CrowdNavConfig(humans=n_pedestrians, robot=robot, **overrides))


@dataclass(frozen=True)
class CrowdNavConfig:
    humans: int = 5
    robot: str = "holonomic"
    circle_radius: float = 4.0
    """[m] humans start near this circle and cross it (the robot's route is its diameter)."""
    discomfort_distance: float = 0.2
    """[m] CrowdNav's discomfort distance: part of the case generator's separation."""
    control_dt: float = 0.25
    """[s] CrowdNav's time step."""
    time_limit: float = 24.0
    """[s] CrowdNav's 25 s limit as it acts (`time >= 25 - 1` ends the episode)."""
    history_len: int = 8
    """k: past states per human in the observation."""
    arena_half_size: float = 6.0
    """[m] the floor (CrowdNav has no walls); every start and goal lies within 4.5 m."""
    crowd: CrowdConfig = CROWDNAV_CROWD

    def __post_init__(self):
        check_int("CrowdNavConfig.humans", self.humans, low=1)
        if self.robot not in ("holonomic", "unicycle"):
            raise ValueError(f"CrowdNavConfig.robot={self.robot!r}: CrowdNav's robots are "
                             "'holonomic' and 'unicycle' (radius 0.3 m, 1 m/s)")
        check_real("CrowdNavConfig.circle_radius", self.circle_radius, low=1.0)
        if self.arena_half_size < self.circle_radius + 1.0:
            raise ValueError(f"CrowdNavConfig.arena_half_size={self.arena_half_size} m must be at "
                             f"least circle_radius + 1 = {self.circle_radius + 1.0} m")

    def nav_config(self) -> NavConfig:
        return NavConfig(robot=self.robot, n_pedestrians=self.humans,
                         arena_half_size=self.arena_half_size, control_dt=self.control_dt,
                         history_len=self.history_len, time_limit=self.time_limit,
                         goal_tolerance=ROBOT_RADIUS, min_goal_distance=0.0,
                         crowd=dataclasses.replace(self.crowd, robot_radius=ROBOT_RADIUS))


MAX_DRAWS = 100000
"""Draws per human before a case counts as unplaceable (CrowdNav would loop forever):
at 20 humans on the 4 m circle, 3 of the 500 test cases (measured)."""


class CaseUnplaceable(ValueError):
    """The circle-crossing generator found no place for every human of a case."""


def legacy_generator(seed: int) -> np.random.Generator:
    """A Generator on MT19937 seeded as `numpy.random.seed(seed)` seeds it: its
    .random() values are numpy.random.random()'s after that call."""
    bits = np.random.MT19937()
    bits._legacy_seeding(seed)
    return np.random.Generator(bits)


def crowdnav_case(seed: int, humans: int, circle_radius: float = 4.0, human_radius: float = 0.3,
                  robot_radius: float = 0.3, discomfort: float = 0.2, v_pref: float = 1.0):
    """(starts (N, 2), goals (N, 2)) [m] of CrowdNav's circle-crossing case `seed`."""
    rng = legacy_generator(seed)
    agents = [(ROBOT_START, ROBOT_GOAL, robot_radius)]  # start, goal, radius
    starts = []
    for _ in range(humans):
        for _ in range(MAX_DRAWS):
            angle = rng.random() * np.pi * 2
            noise_x = (rng.random() - 0.5) * v_pref
            noise_y = (rng.random() - 0.5) * v_pref
            p = np.array([circle_radius * np.cos(angle) + noise_x,
                          circle_radius * np.sin(angle) + noise_y])
            if all(np.linalg.norm(p - s) >= human_radius + r + discomfort and
                   np.linalg.norm(p - g) >= human_radius + r + discomfort for s, g, r in agents):
                break
        else:
            raise CaseUnplaceable(f"case {seed}: no room for human {len(starts) + 1} of {humans} on "
                                  f"the {circle_radius} m circle after {MAX_DRAWS} draws")
        agents.append((p, -p, human_radius))
        starts.append(p)
    starts = np.array(starts)
    return starts, -starts


def point_to_segment_distance(a: np.ndarray, b: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(N,) distance from point p (2,) to each segment a[i] -> b[i] (N, 2)."""
    ab = b - a
    length2 = np.einsum("ij,ij->i", ab, ab)
    u = np.where(length2 > 0, np.einsum("ij,ij->i", p - a, ab) / np.maximum(length2, 1e-300), 0.0)
    closest = a + np.clip(u, 0.0, 1.0)[:, None] * ab
    return np.linalg.norm(closest - p, axis=1)


class CrowdNavEnv(NavigationEnv):
    """CrowdNav's scene; see the module docstring. reset(seed) draws case `seed`."""

    def __init__(self, config: CrowdNavConfig = CrowdNavConfig()):
        self.crowdnav = config
        super().__init__(config.nav_config())
        self.segment_collision = False
        """CrowdNav's geometric test fired during the last step."""
        self.segment_distance = float("inf")
        """[m] the last step's smallest segment distance less the two radii."""

    def reset(self, seed: int | None = None, rng: np.random.Generator | None = None) -> Observation:
        """Case `seed` (CrowdNav's test case i: 1000 + i); with only `rng`, a training
        case: a seed drawn from it, TRAIN_SEED_START or above."""
        if seed is None:
            if rng is None:
                raise ValueError("CrowdNavEnv.reset needs a case seed or an rng")
            seed = TRAIN_SEED_START + int(rng.integers(10 ** 9))
        c = self.crowdnav
        starts, goals = crowdnav_case(seed, c.humans, c.circle_radius, c.crowd.radius,
                                      self.robot.radius, c.discomfort_distance)
        obs = self.reset_to(ROBOT_START, np.pi / 2, ROBOT_GOAL, starts,
                            rng if rng is not None else np.random.default_rng(seed))
        self.crowd.set_goals(goals)
        self.segment_collision, self.segment_distance = False, float("inf")
        return obs

    def commanded_velocity(self, action: np.ndarray) -> np.ndarray:
        """(2,) [m/s] the robot's velocity the action asks for (CrowdNav's action)."""
        if isinstance(self.robot, Holonomic):
            return velocity_from_polar(action)
        if not self.robot.heading_control:
            return np.asarray(action, dtype=float)
        # a unicycle: CrowdNav's v (cos, sin)(theta + r), with the turn over the step
        yaw = self.robot.read_state(self.data)[2] + action[1] * self.config.control_dt
        return action[0] * np.array([np.cos(yaw), np.sin(yaw)])

    def step(self, action) -> tuple[Observation, StepInfo]:
        a = self.robot.check_action(action)
        robot_xy = self.robot.position(self.robot.read_state(self.data))
        rel = self.crowd.position - robot_xy
        rel_v = self.crowd.velocity - self.commanded_velocity(a)
        gap = point_to_segment_distance(rel, rel + rel_v * self.config.control_dt, np.zeros(2))
        gap -= self.crowdnav.crowd.radius + self.robot.radius
        self.segment_distance = float(gap.min())
        self.segment_collision = bool(np.any(gap < 0))
        return super().step(a)
