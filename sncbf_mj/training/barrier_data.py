"""SN-CBF training data: (x, h, label, x', h') per step and per nearby pedestrian.

Rollouts come from nominal controllers with high collision rates, taken in turn by
episode from `DataConfig.policies`: a noisy goal-seeker and a weak potential-field
controller (each with a cruise speed drawn per episode), and optionally the sampling
goal-seeker (the online controller's rule with no barrier: of l sampled actions, the one
whose learned-dynamics prediction is nearest the goal; it reverses toward goals behind
it, as the online controller does), all in the training scene. For the transition from
step t to t+1 and every pedestrian j within `sensing_radius` of the robot at t:
    x, h        ego state and pedestrian j's world-frame history at t
    unsafe      MuJoCo reported contact between the robot and j during the control
                period that ended at t (so the state at t is in, or just out of,
                contact); False at t = 0
    x2, h2      the same at t+1, and unsafe2 for the period ending at t+1
    world       index of the saved world state at t (for boundary refinement)
The training set is the pairs (x, h, unsafe); the CBF term uses (x, h) -> (x2, h2).

With `DataConfig.ego_lead = 1` the ego state leads the history by one control period:
x, unsafe are the ego state and contact at t + 1 (x2, unsafe2 at t + 2) while h, h2 are
still the histories at t, t + 1, and `world` is the world at t + 1. This is the pair the
online controller scores, B(x', h): a candidate's predicted next state against the
history observed now. With synchronous pairs (ego_lead 0, the paper's) that query lies
one period off the training data, in the direction that lets a pedestrian walking into
the robot's path look one period further away than it will be.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
from tqdm import tqdm

from sncbf_mj.controllers.nominal import GoalSeekingConfig, GoalSeekingController
from sncbf_mj.controllers.potential import PotentialConfig
from sncbf_mj.controllers.sampling_pfm import SamplingPFMController, SPFMConfig
from sncbf_mj.controllers.potential_field import PotentialFieldConfig, PotentialFieldController
from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.scenarios.arenas import get_arena
from sncbf_mj.scenarios.sensing import fitted_sensing_radius
from sncbf_mj.robots import NAVIGATION_ROBOTS
from sncbf_mj.scenarios.navigation import NavConfig, NavigationEnv, Observation, WorldState


NOMINAL_POLICIES = ("goal_seeking", "potential_field", "sampling_goal")


@dataclass(frozen=True)
class DataConfig:
    robot: str = "car"
    pedestrians: int = 6
    """Pedestrians in the training scene (6 for navigation, 2 for the hardware twin)."""
    arena: str = "room"
    """The training scene's arena (scenarios.arenas.ARENAS): "room", the twin's 8 m room,
    or "crossing", the density study's; or "crowdnav", CrowdNav's circle-crossing scene
    (scenarios.crowdnav, cases from training seeds, never its test cases)."""
    arena_half_size: float | None = None
    """[m] override of the arena's half side (None: the arena's; the room is small, so
    that nominal controllers meet pedestrians often)."""
    episodes: int = 300
    episode_seconds: float = 15.0
    sensing_radius: float | None = None
    """[m] pedestrians farther than this from the robot give no sample (None: fitted to
    the robot's top speed and braking, scenarios.sensing.fitted_sensing_radius)."""
    history_len: int = 8
    goal_noise: float = 0.15
    """Action noise of the goal-seeker, as a fraction of the action range."""
    cruise_speed_range: tuple[float, float] = (0.5, 2.0)
    """[m/s] each episode's nominal cruise speed is drawn from this range (capped at the
    robot's top speed), so the data cover the speeds a sampling controller will use."""
    pedestrians_see_robot: bool = False
    """Whether ORCA pedestrians avoid the robot (CrowdConfig.sees_robot)."""
    walls: bool = False
    """Walls around the training room (NavConfig.walls): they become static obstacles
    with pairs of their own."""
    policies: tuple[str, ...] = ("goal_seeking", "sampling_goal", "potential_field", "sampling_goal")
    """Nominal controllers, episode ep uses policies[ep % len]: any of NOMINAL_POLICIES.
    "sampling_goal" needs the learned dynamics."""
    ego_lead: int = 1
    """Control periods by which a pair's ego state leads its history: 0 (the paper's
    synchronous pairs) or 1 (the online controller's query, see the module docstring)."""

    def __post_init__(self):
        get_arena(self.arena)
        if self.robot not in NAVIGATION_ROBOTS:
            raise ValueError(f"robot {self.robot!r} is not a robot; choose one of {sorted(NAVIGATION_ROBOTS)}")
        check_int("DataConfig.pedestrians", self.pedestrians, low=0)
        check_int("DataConfig.episodes", self.episodes, low=1)
        check_int("DataConfig.history_len", self.history_len, low=1)
        if self.sensing_radius is not None:
            check_real("DataConfig.sensing_radius", self.sensing_radius, low=0.0, low_open=True)
        check_real("DataConfig.episode_seconds", self.episode_seconds, low=0.0, low_open=True)
        if self.ego_lead not in (0, 1):
            raise ValueError(f"ego_lead must be 0 or 1, not {self.ego_lead}")
        bad = [p for p in self.policies if p not in NOMINAL_POLICIES]
        if bad or not self.policies:
            raise ValueError(f"unknown data policy {bad or self.policies!r}; choose from "
                             f"{NOMINAL_POLICIES}")


    def radius(self) -> float:
        """[m] the sensing radius in use: the given one, or the robot's fitted one."""
        if self.sensing_radius is not None:
            return float(self.sensing_radius)
        return fitted_sensing_radius(self.robot)


def to_neighbour_sets(pairs: PairData, k: int) -> PairData:
    """B-MA-CBF's samples from SN-CBF's pairs: one per step (world state), x as in the
    pairs, h / h2 the current states of the step's sensed pedestrians (k nearest the
    ego, padded: models.bmacbf.neighbour_set), unsafe / unsafe2 = a contact with any of
    them; pedestrian -1 (the whole set)."""
    from sncbf_mj.models.bmacbf import neighbour_set
    order = np.argsort(pairs.world, kind="stable")
    _, starts = np.unique(pairs.world[order], return_index=True)
    groups = np.split(order, starts[1:]) if len(pairs) else []
    first = np.array([g[0] for g in groups], dtype=int)
    sets = lambda col: np.array([neighbour_set(getattr(pairs, col)[g, -1], pairs.x[g[0], :2],  # noqa: E731
                                               np.inf, k) for g in groups]).reshape(-1, k, 4)
    return PairData(x=pairs.x[first], h=sets("h"),
                    unsafe=np.array([pairs.unsafe[g].any() for g in groups], dtype=bool),
                    x2=pairs.x2[first], h2=sets("h2"),
                    unsafe2=np.array([pairs.unsafe2[g].any() for g in groups], dtype=bool),
                    world=pairs.world[first], pedestrian=np.full(len(first), -1, dtype=int),
                    episode=pairs.episode[first])


PAPER_DATA = dict(policies=("goal_seeking", "potential_field"), ego_lead=0)
"""The paper's values of the DataConfig settings whose defaults extend its procedure."""


@dataclass
class PairData:
    x: np.ndarray  # (S, n)
    h: np.ndarray  # (S, k, 4)
    unsafe: np.ndarray  # (S,) bool
    x2: np.ndarray  # (S, n)
    h2: np.ndarray  # (S, k, 4)
    unsafe2: np.ndarray  # (S,) bool
    world: np.ndarray  # (S,) int index into the world-state list
    pedestrian: np.ndarray  # (S,) int
    episode: np.ndarray  # (S,) int

    def __len__(self) -> int:
        return len(self.x)

    def subset(self, mask) -> "PairData":
        return PairData(*(getattr(self, f)[mask] for f in self.__dataclass_fields__))

    def concat(self, other: "PairData", world_offset: int) -> "PairData":
        """Rows of self then other; other's world indices shifted by `world_offset`."""
        fields = list(self.__dataclass_fields__)
        parts = {f: np.concatenate([getattr(self, f), getattr(other, f) + world_offset if f == "world"
                                    else getattr(other, f)]) for f in fields}  # bools stay bool
        return PairData(**parts)

    def class_balance(self) -> dict:
        n_u = int(self.unsafe.sum())
        return {"pairs": len(self), "unsafe": n_u, "safe": len(self) - n_u,
                "unsafe_fraction": n_u / max(1, len(self))}


TRAINING_GOAL_DISTANCE = {"room": 3.0}
"""[m] start-to-goal distance of training episodes where it differs from the arena's
(the room's data episodes use shorter routes than its evaluation episodes)."""


def make_env(cfg: DataConfig) -> NavigationEnv:
    """The data episodes' scenario: the arena's, with the episode length and history of
    cfg, and (where the data changes them) its size, route length and walls."""
    arena = get_arena(cfg.arena)
    overrides = {"history_len": cfg.history_len, "time_limit": cfg.episode_seconds}
    if cfg.arena_half_size is not None:
        overrides["arena_half_size"] = cfg.arena_half_size
    if cfg.arena in TRAINING_GOAL_DISTANCE:
        overrides["min_goal_distance"] = TRAINING_GOAL_DISTANCE[cfg.arena]
    if cfg.walls:
        overrides["walls"] = True
    return arena.make_env(cfg.robot, cfg.pedestrians, cfg.pedestrians_see_robot, **overrides)


Policy = Callable[[Observation], np.ndarray]


def nominal_policy(cfg: DataConfig, robot, ep: int, rng: np.random.Generator,
                   dynamics=None) -> Policy:
    """Episode ep's nominal controller, cfg.policies[ep % len]; the goal-seeker and the
    potential field get a cruise speed drawn from cfg.cruise_speed_range."""
    name = cfg.policies[ep % len(cfg.policies)]
    if name not in NOMINAL_POLICIES:
        raise ValueError(f"unknown data policy {name!r}; choose from {NOMINAL_POLICIES}")
    if name == "sampling_goal":
        if dynamics is None:
            raise ValueError("the sampling_goal data policy needs the learned dynamics: "
                             "pass dynamics= to collect_pairs")
        gen = torch.Generator().manual_seed(int(rng.integers(2 ** 62)))
        greedy = SamplingPFMController(robot, dynamics, SPFMConfig(potential=PotentialConfig(eta=0.0)), gen)
        return lambda obs: greedy.decide(obs).action
    cruise = float(rng.uniform(*cfg.cruise_speed_range))
    if name == "goal_seeking":
        seeker = GoalSeekingController(robot, GoalSeekingConfig(cruise_speed=cruise,
                                                                noise=cfg.goal_noise), rng)
        return lambda obs: seeker(obs.ego, obs.goal)
    field = PotentialFieldController(
        robot, PotentialFieldConfig(gain=0.3, seek=GoalSeekingConfig(cruise_speed=cruise)))
    return lambda obs: field(obs.ego, obs.goal, obs.obstacles_world[:, -1, :2])


def collect_pairs(cfg: DataConfig, env: NavigationEnv | None = None, progress: bool = True,
                  policy: Callable[[int, np.random.Generator], Policy] | None = None,
                  episodes: int | None = None, rng: np.random.Generator | None = None,
                  episode_offset: int = 0, desc: str = "SN-CBF data", dynamics=None,
                  seed: int = 0) -> tuple[PairData, list[WorldState]]:
    """Pairs and the world state of every step. `policy(ep, rng)` gives episode ep's
    controller (default: the nominal ones, which may need `dynamics`); `episodes`
    overrides cfg.episodes; the episodes draw from `rng`, default one seeded with `seed`."""
    env = env or make_env(cfg)
    rng = np.random.default_rng(seed) if rng is None else rng
    robot = env.robot
    policy = policy or (lambda ep, r: nominal_policy(cfg, robot, ep, r, dynamics))
    rows = {k: [] for k in PairData.__dataclass_fields__}
    worlds: list[WorldState] = []
    steps = int(round(cfg.episode_seconds / env.config.control_dt))
    r2 = cfg.radius() ** 2
    n_eps = cfg.episodes if episodes is None else episodes
    for ep in tqdm(range(episode_offset, episode_offset + n_eps), desc=desc, disable=not progress):
        obs = env.reset(rng=rng)
        act = policy(ep, rng)
        unsafe_now = np.zeros(env.n_obstacles, dtype=bool)
        h_before = None  # histories one period earlier (ego_lead 1)
        for _ in range(steps):
            world_id = len(worlds)
            worlds.append(env.get_world_state())
            x, h = obs.ego, obs.obstacles_world
            ped_xy = h[:, -1, :2]
            obs, info = env.step(act(obs))
            unsafe_next = np.zeros(env.n_obstacles, dtype=bool)
            unsafe_next[list(info.colliders)] = True
            d2 = np.sum((ped_xy - x[:2]) ** 2, axis=1)
            # pair (x_t, h_{t-lead}) -> (x_{t+1}, h_{t+1-lead}); with lead 1 the first
            # step has no earlier history and gives no pair
            h_pair, h2_pair = (h, obs.obstacles_world) if cfg.ego_lead == 0 else (h_before, h)
            for j in np.flatnonzero(d2 <= r2) if h_pair is not None else ():
                for k, v in (("x", x), ("h", h_pair[j]), ("unsafe", unsafe_now[j]),
                             ("x2", obs.ego), ("h2", h2_pair[j]), ("unsafe2", unsafe_next[j]),
                             ("world", world_id), ("pedestrian", j), ("episode", ep)):
                    rows[k].append(v)
            unsafe_now, h_before = unsafe_next, h
            if info.goal_reached:
                env.set_goal(env.draw_goal(rng, margin=0.5))
    data = PairData(**{k: np.asarray(v) for k, v in rows.items()})
    return data, worlds
