"""The one interface every obstacle mover sits behind (ORCA crowds now, IDM traffic next).

A mover owns the planar motion of N kinematic obstacles. Once per control period the
scenario asks it for velocities; the physics then moves the obstacles' mocap bodies
along them every substep and writes the true positions back into `position`. The mover
never sees the robot's dynamics, only (when it reacts to the robot) its position and
velocity.
"""
from __future__ import annotations

from typing import Any, Protocol

import numpy as np


class ObstacleMover(Protocol):
    n: int
    """Number of obstacles."""
    position: np.ndarray
    """(N, 2) [m] current positions; the scenario overwrites them with the physics' truth."""

    def reset(self, rng: np.random.Generator, position: np.ndarray) -> None:
        """Start an episode with obstacles at rest at `position` (N, 2); draws from `rng`."""

    def step(self, robot_xy: np.ndarray, robot_velocity: np.ndarray) -> np.ndarray:
        """(N, 2) [m/s] velocities held over the next control period."""

    def get_state(self) -> Any:
        """Everything needed to restore the mover exactly."""

    def set_state(self, state: Any) -> None: ...
