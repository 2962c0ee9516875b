"""Viability labels: a collected state is unsafe when no plan of a small library avoids
its pedestrian for H control periods in MuJoCo.

Contact labels mark only the states already in contact, so a barrier trained on them
puts its zero level set where contact is one or two periods away, and a state it calls
safe may have no escape left. Here every safe pair is checked from its own restored
world against the pedestrians' true futures (privileged simulator access, training
only): the robot tries each plan, a constant action held for H periods or held for
H // 2 and then the robot's stop action, and the pair is viable when one plan keeps
clear of the pair's pedestrian throughout. Non-viable pairs move to D_u, so that the
learned set B > 0 lies inside the set from which some action keeps the robot clear.

The check stops a plan early once the pedestrian is too far to reach the robot within
the periods left (`CLOSING_SPEED_BOUND`), and tries first the plan that last succeeded
in the same episode, so most pairs cost one short rollout.
"""
from __future__ import annotations

import numpy as np
from tqdm import tqdm

from sncbf_mj.controllers.privileged_planner import plan_library
from sncbf_mj.scenarios.navigation import NavigationEnv, WorldState
from sncbf_mj.training.barrier_data import PairData

GRADE_FLOOR = 0.05
"""Smallest safe-margin grade (a safe pair with few escapes still asks B > 0)."""

CLOSING_SPEED_BOUND = 5.0
"""[m/s] a bound on how fast the robot and a pedestrian can close on each other (robot
speed plus pedestrian speed), for ending a plan once contact is out of reach."""


def plans(robot, grid: int) -> list[tuple[np.ndarray, bool]]:
    """(action, then_stop) pairs: every constant action of the grid held for the whole
    horizon, and the same held for half of it and then the robot's stop action."""
    constant = plan_library(robot, grid)
    return [(a, False) for a in constant] + [(a, True) for a in constant]


def _clear(env: NavigationEnv, world: WorldState, pedestrian: int, action: np.ndarray,
           then_stop: bool, horizon: int, reach: float) -> bool:
    """Whether this plan, simulated from `world`, never touches `pedestrian`."""
    env.set_world_state(world)
    env.physics.uncull()
    dt = env.config.control_dt
    obs = None
    for t in range(horizon):
        if then_stop and t == horizon // 2:
            action = env.robot.stop_action(obs.ego)
        obs, info = env.step(action)
        if pedestrian in info.colliders:
            return False
        gap = np.linalg.norm(obs.obstacles_world[pedestrian, -1, :2] - obs.ego[:2]) - reach
        if gap > (horizon - 1 - t) * dt * CLOSING_SPEED_BOUND:
            return True  # it cannot reach the robot in the periods left
    return True


def viability_labels(pairs: PairData, worlds: list[WorldState], env: NavigationEnv,
                     horizon: int, grid: int, progress: bool = True) -> np.ndarray:
    """(S,) bool: the safe pairs from whose world no plan avoids their pedestrian for
    `horizon` periods. Pairs already unsafe are not checked (False)."""
    library = plans(env.robot, grid)
    reach = env.physics.robot_reach + env.obstacle_radius()
    out = np.zeros(len(pairs), dtype=bool)
    last_good: dict[int, int] = {}  # episode -> index of the plan that last succeeded
    for i in tqdm(np.flatnonzero(~pairs.unsafe), desc="viability labels", disable=not progress):
        world, j, ep = worlds[int(pairs.world[i])], int(pairs.pedestrian[i]), int(pairs.episode[i])
        first = last_good.get(ep, 0)
        order = [first, *(k for k in range(len(library)) if k != first)]
        for k in order:
            if _clear(env, world, j, *library[k], horizon, reach):
                last_good[ep] = k
                break
        else:
            out[i] = True
    return out


def apply_labels(pairs: PairData, doomed: np.ndarray) -> PairData:
    """A copy of `pairs` with the `doomed` pairs unsafe, and each pair whose next state
    is a doomed pair's (same episode and pedestrian, the next world) unsafe2 too."""
    unsafe, unsafe2 = pairs.unsafe | doomed, pairs.unsafe2.copy()
    index = {k: i for i, k in enumerate(zip(pairs.episode, pairs.pedestrian, pairs.world))}
    for i in np.flatnonzero(doomed):
        prev = index.get((pairs.episode[i], pairs.pedestrian[i], pairs.world[i] - 1))
        if prev is not None:
            unsafe2[prev] = True
    fields = {f: getattr(pairs, f) for f in pairs.__dataclass_fields__}
    return PairData(**{**fields, "unsafe": unsafe, "unsafe2": unsafe2})


def escape_fractions(pairs: PairData, worlds: list[WorldState], robot, dynamics, reach: float,
                     horizon: int, grid: int, near: float, batch: int = 65536) -> np.ndarray:
    """(S,) float in [0, 1]: for each safe pair whose pedestrian is within `near` [m] of
    the robot (centre distance less `reach`, the robot's reach plus the pedestrian's
    radius), the fraction of the constant actions of a `grid`^m grid (held `horizon`
    periods, through the learned `dynamics`) that keep the robot's centre farther than
    `reach` from the pedestrian's logged future (its positions in the following worlds
    of the same episode: blind pedestrians walk the same whatever the robot does); 1 for
    farther safe pairs, 0 for unsafe ones. A graded distance from the doomed set
    (fraction 0), cheap enough for every pair (the MuJoCo check of `viability_labels`
    costs about 1 s per pair for the whole library); LossConfig.grade_weight uses it.
    With DataConfig.ego_lead 1, x is the ego state at the pair's world, as here."""
    import torch
    library = torch.as_tensor(plan_library(robot, grid), dtype=torch.float32)  # (P, m)
    positions = np.stack([w.history[-1, :, :2] for w in worlds])  # (W, N, 2)
    times = np.array([w.time for w in worlds])
    gap = np.linalg.norm(pairs.h[:, -1, :2] - pairs.x[:, :2], axis=1) - reach
    out = np.where(pairs.unsafe, 0.0, 1.0)
    rows = np.flatnonzero(~pairs.unsafe & (gap < near))
    W, P = len(worlds), len(library)
    # future index w + k, valid while still in the same episode (time keeps rising)
    future = pairs.world[rows, None] + np.arange(1, horizon + 1)[None]  # (R, H)
    valid = future < W
    future = np.minimum(future, W - 1)
    rising = np.diff(times, prepend=-np.inf) > 0  # world w continues w - 1's episode
    # (R, H) the pedestrian's future is logged: every world up to w + k continues the episode
    cont = np.logical_and.accumulate(rising[future] & valid, axis=1)
    ped = positions[future, pairs.pedestrian[rows, None]]  # (R, H, 2)
    per_pair = max(1, batch // P)
    for lo in range(0, len(rows), per_pair):
        sl = slice(lo, lo + per_pair)
        x = torch.as_tensor(pairs.x[rows[sl]], dtype=torch.float32)
        n = len(x)
        state = x[:, None].expand(n, P, x.shape[1]).reshape(n * P, -1)
        acts = library[None].expand(n, P, -1).reshape(n * P, -1)
        hit = np.zeros((n, P), dtype=bool)
        with torch.no_grad():
            for k in range(horizon):
                state = dynamics.predict(state, acts)
                d = np.linalg.norm(state[:, :2].numpy().reshape(n, P, 2) - ped[sl, k, None], axis=2)
                hit |= (d < reach) & cont[sl, k, None]
        out[rows[sl]] = 1.0 - hit.mean(axis=1)
    return out


def margin_grades(fractions: np.ndarray, full_fraction: float) -> np.ndarray:
    """(S,) grades in [GRADE_FLOOR, 1] from escape fractions: fraction / full_fraction,
    capped at 1."""
    return np.clip(np.asarray(fractions, dtype=float) / full_fraction, GRADE_FLOOR, 1.0)
