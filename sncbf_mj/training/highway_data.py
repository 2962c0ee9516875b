"""Training data for the highway's learned dynamics and SN-CBF, from MuJoCo rollouts.

Episodes run exploratory meta-action policies among the training traffic (6
vehicles): each decision draws a meta-action uniformly with probability `explore`,
otherwise repeats the previous one (so lane changes are completed and speeds are
held). An episode ends at its first collision or after its duration.

Per decision t the collector keeps
    dynamics rows   (x_t, u_t, x_{t+1})   u = (target lane centre - y [m], target speed
                    [m/s]) after the meta-action (what the driver then tracks); rows
                    whose period had a contact are left out
    SN-CBF pairs    as training.barrier_data's with ego_lead 1: x = x_{t+1}, h = vehicle
                    j's history at t, unsafe = a contact with j during the period ending
                    at t+1; (x2, h2) one decision later; every vehicle within the
                    sensing radius of the ego at t; world = the world state at t+1.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tqdm import tqdm

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.movers.traffic import TrafficConfig
from sncbf_mj.scenarios.highway import HighwayConfig, HighwayEnv
from sncbf_mj.scenarios.meta_actions import META_ACTIONS, apply_meta_action
from sncbf_mj.training.barrier_data import PairData


@dataclass(frozen=True)
class HighwayDataConfig:
    vehicles: int = 6
    episodes: int = 250
    explore: float = 0.5
    """Probability of a fresh uniform meta-action at each decision."""
    sensing_radius: float = 80.0
    """[m] vehicles farther from the ego give no pair (the controller treats them as safe;
    docs/highway.md compares 40 m)."""
    traffic_speed_range: tuple[float, float] = (14.0, 24.0)
    """[m/s] the training traffic's initial and target speeds: wider than the
    deployment's (21-24), so the 6-vehicle data hold the closing speeds of dense traffic."""

    def __post_init__(self):
        check_int("HighwayDataConfig.vehicles", self.vehicles, low=1)
        check_int("HighwayDataConfig.episodes", self.episodes, low=1)
        check_real("HighwayDataConfig.explore", self.explore, low=0.0, high=1.0)
        check_real("HighwayDataConfig.sensing_radius", self.sensing_radius, low=0.0, low_open=True)
        if len(self.traffic_speed_range) != 2:
            raise ValueError("HighwayDataConfig.traffic_speed_range is (low, high) [m/s], got "
                             f"{self.traffic_speed_range}")
        TrafficConfig(speed_range=tuple(self.traffic_speed_range))  # refuses a bad range


def driver_input(env: HighwayEnv, state: np.ndarray, action: int):
    """(2,) the dynamics input of `action` from the current targets: (target lane centre
    - y [m], target speed [m/s]), and the targets it leads to."""
    t = apply_meta_action(env.targets, action, env.config.traffic.lanes, float(state[3]))
    return np.array([env.lanes_y[t.lane] - state[1], t.speed]), t


def make_data_env(cfg: HighwayDataConfig) -> HighwayEnv:
    return HighwayEnv(HighwayConfig(vehicles=cfg.vehicles,
                                    traffic=TrafficConfig(speed_range=cfg.traffic_speed_range)))


@dataclass
class DynamicsRows:
    state: np.ndarray  # (T, 7)
    action: np.ndarray  # (T, 2)
    next_state: np.ndarray  # (T, 7)
    episode: np.ndarray  # (T,)


def collect_highway(cfg: HighwayDataConfig, seed: int = 0, progress: bool = True,
                    env: HighwayEnv | None = None, controller=None, episodes: int | None = None,
                    episode_offset: int = 0, desc: str = "highway data"):
    """(DynamicsRows, PairData, terminal (S,) bool: pairs at an episode's end, which have
    no next state, world states, episode stats). `controller` (a meta-action controller:
    reset(state), decide(obs) -> Decision), when given, replaces the exploratory policy
    (e.g. the SN-CBF controller, on-policy);
    `episodes` overrides cfg.episodes; episode numbers start at `episode_offset`."""
    env = env or make_data_env(cfg)
    rng = np.random.default_rng(seed)
    dyn = {k: [] for k in ("state", "action", "next_state", "episode")}
    rows = {k: [] for k in PairData.__dataclass_fields__}
    worlds, collisions, steps, terminal = [], 0, 0, []
    r2 = cfg.sensing_radius ** 2
    n_act = len(META_ACTIONS)
    n_eps = cfg.episodes if episodes is None else episodes
    for ep in tqdm(range(episode_offset, episode_offset + n_eps), desc=desc, disable=not progress):
        obs = env.reset(rng=rng)
        if controller is not None:
            controller.reset(obs.ego)
        a = int(rng.integers(n_act))
        pending = []  # pairs waiting for their next state
        while True:
            if controller is not None:
                a = int(controller.decide(obs).action)
            elif rng.random() < cfg.explore:
                a = int(rng.integers(n_act))
            x, h = obs.ego, obs.obstacles_world
            u, _ = driver_input(env, x, a)
            obs, info = env.step(a)
            steps += 1
            if not info.collision:
                for k, v in (("state", x), ("action", u), ("next_state", obs.ego), ("episode", ep)):
                    dyn[k].append(v)
            hit = np.zeros(env.n_obstacles, dtype=bool)
            hit[list(info.colliders)] = True
            world_id = len(worlds)
            worlds.append(env.get_world_state())
            # complete last decision's pairs with this decision's end as their next state
            for row in pending:
                row.update(x2=obs.ego, h2=h[row["pedestrian"]], unsafe2=hit[row["pedestrian"]])
                for k, v in row.items():
                    rows[k].append(v)
                terminal.append(False)
            near = np.flatnonzero(np.sum((h[:, -1, :2] - x[:2]) ** 2, axis=1) <= r2)
            pending = [dict(x=obs.ego, h=h[j], unsafe=hit[j], world=world_id, pedestrian=j,
                            episode=ep) for j in near]
            if info.done:
                collisions += info.collision
                # the last pairs get themselves as next state, flagged by unsafe2 = unsafe
                for row in pending:
                    row.update(x2=row["x"], h2=row["h"], unsafe2=row["unsafe"])
                    for k, v in row.items():
                        rows[k].append(v)
                    terminal.append(True)
                break
    dyn_rows = DynamicsRows(*(np.asarray(dyn[k], dtype=float if k != "episode" else int)
                              for k in ("state", "action", "next_state", "episode")))
    order = ("x", "h", "unsafe", "x2", "h2", "unsafe2", "world", "pedestrian", "episode")
    pairs = PairData(**{k: np.asarray(rows[k]) for k in order})
    stats = {"episodes": n_eps, "decisions": steps, "collisions": collisions,
             "pairs": len(pairs), "unsafe_pairs": int(pairs.unsafe.sum()),
             "dynamics_rows": len(dyn_rows.state)}
    return dyn_rows, pairs, np.asarray(terminal, dtype=bool), worlds, stats
