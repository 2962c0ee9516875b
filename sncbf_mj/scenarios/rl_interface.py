"""The fixed-size observation and normalised action that RL policies see, at any density.

    obs = RLInterface(robot, nearest=6, history=4).observation(o)   # o: an Observation
    ego          (state_dim - 3,)       the robot's own motion, state[3:] (velocities, steer)
    goal         (2,)                   the goal in the robot frame [m] (x forward, y left)
    pedestrians  (nearest * history * 4,)
                                        the `nearest` pedestrians within `sensing_radius`,
                                        nearest first (by current distance): for each, the
                                        last `history` robot-frame states, oldest first,
                                        each (x, y [m], vx, vy [m/s]); zeros where padded.
                                        Flat, as RL libraries expect of a vector (SB3's
                                        checker warns of any other shape);
                                        `pedestrian_states` gives the (nearest, history,
                                        4) view
    mask         (nearest,)             1 for a real pedestrian, 0 for padding
    approach     (nearest, 4)           only with approach_features=True: per row, the
                                        current centre distance [m], closing speed [m/s],
                                        time of closest approach [s] (in [0, horizon])
                                        and distance at it [m], under constant relative
                                        velocity; padded rows read as a pedestrian that
                                        never comes nearer than the sensing radius

The pedestrian rows are sorted by distance, so the observation does not depend on the
order in which the scenario lists them, and pedestrians beyond the `nearest` closest do
not enter it. With fewer pedestrians than `nearest` (or none) the rows are padded and
masked: the shapes never change with the density, and are never empty.

Actions are normalised: a in [-1, 1]^action_dim maps linearly onto the robot's box,
-1 -> action_low and +1 -> action_high. Out-of-range values raise; nothing is clipped.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from gymnasium import spaces

from sncbf_mj.common.validation import check_int, check_real
from sncbf_mj.robots.base import Robot
from sncbf_mj.scenarios.base import Observation, to_robot_frame

EGO_BOUND = 1e3
"""Finite bound on |ego| entries (velocities, steer): far beyond anything physical."""
SPEED_BOUND = 100.0
"""[m/s] finite bound on a pedestrian's observed speed components."""


@dataclass(frozen=True)
class RLInterface:
    robot: Robot
    nearest: int = 6
    """K: pedestrians in the observation (the nearest K; padded when fewer)."""
    history: int = 4
    """h: past states per pedestrian (the last h of the scenario's k)."""
    sensing_radius: float | None = 5.0
    """[m] pedestrians farther than this from the robot's root are not observed (their
    rows are padding); None: the nearest K at any distance. Far pedestrians are
    irrelevant to the next seconds but, in metres, dominate an MLP's input: PPO trained
    with every pedestrian observed did not learn (docs/ppo.md)."""
    approach_features: bool = False
    """Add the `approach` key: each row's constant-velocity closest approach to the
    robot (relative velocity = the pedestrian's minus the robot's own, robot frame).
    The quantities a collision depends on, handed to the network directly; padding
    reads as harmless ("far, never closer") rather than as zeros."""
    approach_horizon: float = 5.0
    """[s] time of closest approach is capped at this."""
    extent: float = 1000.0
    """[m] bound on every relative position: far beyond any arena (the arenas have no
    walls by default, so a robot may drive off one)."""

    def __post_init__(self):
        check_int("RLInterface.nearest", self.nearest, low=1,
                  fix="the observation needs at least one (possibly padded) pedestrian row")
        check_int("RLInterface.history", self.history, low=1)
        if self.sensing_radius is not None:
            check_real("RLInterface.sensing_radius", self.sensing_radius, low=0.0, low_open=True)
        check_real("RLInterface.extent", self.extent, low=0.0, low_open=True)
        check_real("RLInterface.approach_horizon", self.approach_horizon, low=0.0, low_open=True)
        if self.approach_features:
            self._ego_velocity(np.zeros(self.robot.state_dim))  # the robot must have one

    # -- spaces ----------------------------------------------------------------------
    @property
    def observation_space(self) -> spaces.Dict:
        e, k, h = self.extent, self.nearest, self.history
        ped_high = np.broadcast_to(np.array([e, e, SPEED_BOUND, SPEED_BOUND]), (k, h, 4))
        n_ego = self.robot.state_dim - 3
        extra = {}
        if self.approach_features:
            hi = np.broadcast_to(np.array([e, 2 * SPEED_BOUND, self.approach_horizon, e]), (k, 4))
            lo = np.broadcast_to(np.array([0.0, -2 * SPEED_BOUND, 0.0, 0.0]), (k, 4))
            extra["approach"] = spaces.Box(lo.astype(np.float32), hi.astype(np.float32),
                                           dtype=np.float32)
        ped_high = ped_high.reshape(-1).astype(np.float32)
        return spaces.Dict({
            "ego": spaces.Box(-EGO_BOUND, EGO_BOUND, (n_ego,), np.float32),
            "goal": spaces.Box(-e, e, (2,), np.float32),
            "pedestrians": spaces.Box(-ped_high, ped_high, dtype=np.float32),
            "mask": spaces.Box(0.0, 1.0, (k,), np.float32),
            **extra,
        })

    @property
    def action_space(self) -> spaces.Box:
        return spaces.Box(-1.0, 1.0, (len(self.robot.action_low),), np.float32)

    # -- observation -----------------------------------------------------------------
    def observation(self, o: Observation, n_movers: int | None = None) -> dict[str, np.ndarray]:
        """The fixed-size observation of `o`. n_movers: only the first n rows of
        o.obstacles are pedestrians (static walls follow them); None: all rows."""
        if self.robot.state_dim <= 3:
            raise ValueError(f"robot {self.robot.name!r} has no motion state beyond its pose")
        k_have = o.obstacles_world.shape[1]
        if self.history > k_have:
            raise ValueError(f"RLInterface.history={self.history} needs the scenario to keep at "
                             f"least that many past states (NavConfig.history_len={k_have}); "
                             "raise history_len or lower history")
        rel = o.obstacles[:n_movers] if n_movers is not None else o.obstacles
        rel = rel[:, -self.history:]
        peds = np.zeros((self.nearest, self.history, 4), np.float32)
        mask = np.zeros(self.nearest, np.float32)
        if len(rel):
            d2 = np.einsum("ij,ij->i", rel[:, -1, :2], rel[:, -1, :2])
            order = np.argsort(d2, kind="stable")[:self.nearest]
            if self.sensing_radius is not None:
                order = order[d2[order] <= self.sensing_radius ** 2]
            peds[:len(order)] = rel[order]
            mask[:len(order)] = 1.0
        goal = to_robot_frame(np.r_[o.goal, 0.0, 0.0], o.ego)[:2].astype(np.float32)
        if np.any(np.abs(goal) > self.extent) or np.any(np.abs(peds[..., :2]) > self.extent):
            raise ValueError(f"a relative position exceeds RLInterface.extent={self.extent} m; "
                             "the robot has left the arena far behind")
        out = {"ego": o.ego[3:].astype(np.float32), "goal": goal,
               "pedestrians": peds.reshape(-1), "mask": mask}
        if self.approach_features:
            out["approach"] = self._approach(peds[:, -1], mask, o.ego)
        return out

    def pedestrian_states(self, observation: dict) -> np.ndarray:
        """(nearest, history, 4) view of an observation's pedestrian rows."""
        return np.asarray(observation["pedestrians"]).reshape(self.nearest, self.history, 4)

    def _ego_velocity(self, state: np.ndarray) -> np.ndarray:
        """(2,) the robot's velocity in its own frame [m/s]."""
        names = self.robot.state_names[3:5]
        if names == ("v_forward", "v_lateral"):
            return np.asarray(state[3:5], dtype=np.float64)
        if names == ("vx", "vy"):  # world frame
            return to_robot_frame(np.r_[0.0, 0.0, state[3:5]], state)[2:]
        raise ValueError(f"RLInterface.approach_features: robot {self.robot.name!r} has no "
                         f"planar velocity in its state {self.robot.state_names}; turn it off")

    def _approach(self, current: np.ndarray, mask: np.ndarray, ego: np.ndarray) -> np.ndarray:
        """(nearest, 4) closest-approach features of the rows' current states (nearest, 4)."""
        far = self.sensing_radius if self.sensing_radius is not None else self.extent
        out = np.tile(np.array([far, 0.0, self.approach_horizon, far], np.float32),
                      (self.nearest, 1))
        real = mask > 0
        if real.any():
            p = current[real, :2].astype(np.float64)
            v = current[real, 2:].astype(np.float64) - self._ego_velocity(ego)
            dist = np.linalg.norm(p, axis=1)
            approaching = -np.einsum("ij,ij->i", p, v)  # |p| times the closing speed
            closing = approaching / np.maximum(dist, 1e-9)
            t = approaching / np.maximum(np.einsum("ij,ij->i", v, v), 1e-9)
            t = np.minimum(np.maximum(t, 0.0), self.approach_horizon)
            closest = np.linalg.norm(p + v * t[:, None], axis=1)
            out[real] = np.stack([dist, closing, t, closest], axis=1)
        return out

    # -- actions ---------------------------------------------------------------------
    def to_robot_action(self, normalised) -> np.ndarray:
        """(action_dim,) in [-1, 1] -> the robot's action (float64, inside its box)."""
        a = np.asarray(normalised, dtype=np.float64).reshape(-1)
        if a.shape != (len(self.robot.action_low),) or not np.all(np.isfinite(a)):
            raise ValueError(f"normalised action must be finite with shape "
                             f"({len(self.robot.action_low)},), got {normalised!r}")
        if np.any(np.abs(a) > 1.0):
            raise ValueError(f"normalised action {a} is outside [-1, 1]; clip it in the policy "
                             "if that is what you want")
        t = 0.5 * (a + 1.0)
        lo, hi = self.robot.action_low, self.robot.action_high
        return lo * (1.0 - t) + hi * t

    def to_normalised(self, action) -> np.ndarray:
        """The inverse of to_robot_action: (..., action_dim) robot actions -> [-1, 1]."""
        lo, hi = self.robot.action_low, self.robot.action_high
        return 2.0 * (np.asarray(action, dtype=np.float64) - lo) / (hi - lo) - 1.0
