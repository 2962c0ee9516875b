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
