"""Compose arena + one robot + N pedestrians into one MjModel with MjSpec.

Nothing is copy-pasted per N: the pedestrian template (`assets/pedestrian.xml`) is read
once and its body is cloned in code.

Collision bits (contact iff `contype_a & conaffinity_b or contype_b & conaffinity_a`):

    geom         contype  conaffinity   touches
    floor        1        1             robot
    robot        1        3             floor, pedestrians
    pedestrian   2        0             robot only
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sncbf_mj.common.paths import asset

ROBOT_PREFIX = "robot/"
PEDESTRIAN_PREFIX = "ped"
PEDESTRIAN_PARK_Z = -50.0  # [m] initial height of a pedestrian before reset places it


@dataclass(frozen=True)
class SceneSpec:
    """What goes into one scene."""

    robot_asset: str
    """MJCF file name of the robot in `assets/`."""
    n_pedestrians: int = 6
    """Number of mocap pedestrians, 0 or more."""
    pedestrian_radius: float = 0.3
    """[m] capsule radius of every pedestrian."""
    arena_half_size: float = 5.0
    """[m] half the side of the square floor."""
    timestep: float = 0.005
    """[s] physics timestep."""
    walls: bool = False
    """Four walls on the floor's edge at +-arena_half_size (inner faces), touching the
    robot only; wall w is obstacle index n_pedestrians + w."""


def pedestrian_body_name(i: int) -> str:
    return f"{PEDESTRIAN_PREFIX}{i}"


def build_scene(spec: SceneSpec) -> mujoco.MjModel:
    """Compile the scene. Pedestrian i is body `ped{i}` with geom `ped{i}/body`."""
    if spec.n_pedestrians < 0:
        raise ValueError(f"n_pedestrians must be >= 0, got {spec.n_pedestrians}")
    if spec.pedestrian_radius <= 0:
        raise ValueError(f"pedestrian_radius must be > 0, got {spec.pedestrian_radius}")
    arena = mujoco.MjSpec.from_file(str(asset("arena.xml")))
    arena.option.timestep = spec.timestep
    floor = arena.geom("floor")
    floor.size = [spec.arena_half_size + 1.0, spec.arena_half_size + 1.0, 0.1]
    top = arena.camera("top")
    # Fit the whole floor in the top camera's 45 degree field of view.
    top.pos = [0.0, 0.0, 2.6 * spec.arena_half_size]

    robot = mujoco.MjSpec.from_file(str(asset(spec.robot_asset)))
    arena.attach(robot, prefix=ROBOT_PREFIX, frame=arena.worldbody.add_frame())

    template = mujoco.MjSpec.from_file(str(asset("pedestrian.xml")))
    tgeom = template.body("pedestrian").first_geom()
    half_length = float(tgeom.size[1])
    for i in range(spec.n_pedestrians):
        body = arena.worldbody.add_body(
            name=pedestrian_body_name(i), mocap=True,
            pos=[2.0 * spec.pedestrian_radius * i, 0.0, PEDESTRIAN_PARK_Z])
        body.add_geom(
            name=f"{pedestrian_body_name(i)}/body", type=tgeom.type,
            size=[spec.pedestrian_radius, half_length, 0.0], pos=tgeom.pos,
            contype=tgeom.contype, conaffinity=tgeom.conaffinity, rgba=tgeom.rgba)
    if spec.walls:
        h, t = spec.arena_half_size, WALL_THICKNESS / 2
        for w, (cx, cy, sx, sy) in enumerate(wall_boxes(h)):
            arena.worldbody.add_geom(name=wall_geom_name(w), type=mujoco.mjtGeom.mjGEOM_BOX,
                                     size=[sx, sy, WALL_HEIGHT / 2], pos=[cx, cy, WALL_HEIGHT / 2],
                                     contype=2, conaffinity=0, rgba=[0.55, 0.55, 0.6, 1.0])
    return arena.compile()


WALL_THICKNESS = 0.1  # [m]
WALL_HEIGHT = 0.5  # [m]
N_WALLS = 4


def wall_geom_name(w: int) -> str:
    return f"wall{w}"


def wall_boxes(half: float) -> list[tuple[float, float, float, float]]:
    """(centre x, centre y, half size x, half size y) of the 4 walls whose inner faces
    are at x = +-half and y = +-half: east, west, north, south."""
    t = WALL_THICKNESS / 2
    long = half + WALL_THICKNESS
    return [(half + t, 0.0, t, long), (-half - t, 0.0, t, long),
            (0.0, half + t, long, t), (0.0, -half - t, long, t)]


@dataclass(frozen=True)
class SceneIndex:
    """Name lookups done once: ids of robot geoms, pedestrian geoms and mocap slots."""

    robot_geoms: np.ndarray
    """(n_robot_geoms,) geom ids of every collidable robot geom."""
    pedestrian_geoms: np.ndarray
    """(N,) geom id of pedestrian i."""
    pedestrian_bodies: np.ndarray
    """(N,) body id of pedestrian i."""
    pedestrian_mocap: np.ndarray
    """(N,) mocap slot of pedestrian i."""
    pedestrian_of_geom: np.ndarray
    """(ngeom,) obstacle index of a geom (pedestrians, then walls), -1 for other geoms."""
    is_robot_geom: np.ndarray
    """(ngeom,) bool."""
    wall_geoms: np.ndarray
    """(W,) geom ids of the walls (W = 0 or 4); wall w is obstacle n_pedestrians + w in
    `pedestrian_of_geom`, so its contacts are collisions like any obstacle's."""

    @classmethod
    def from_model(cls, model: mujoco.MjModel, n_pedestrians: int,
                   obstacle_prefix: str = PEDESTRIAN_PREFIX) -> "SceneIndex":
        """Obstacle i is the body `{obstacle_prefix}{i}` with geom `{obstacle_prefix}{i}/body`."""
        robot_root = model.body(ROBOT_PREFIX + _root_body_name(model)).id
        robot_geoms = np.array([g for g in range(model.ngeom)
                                if model.body_rootid[model.geom_bodyid[g]] == robot_root
                                and (model.geom_contype[g] or model.geom_conaffinity[g])],
                               dtype=np.int64)
        ped_geoms = np.array([model.geom(f"{obstacle_prefix}{i}/body").id
                              for i in range(n_pedestrians)], dtype=np.int64)
        ped_bodies = model.geom_bodyid[ped_geoms].astype(np.int64)
        ped_mocap = model.body_mocapid[ped_bodies].astype(np.int64)
        of_geom = np.full(model.ngeom, -1, dtype=np.int64)
        of_geom[ped_geoms] = np.arange(n_pedestrians)
        walls = np.array([g for g in range(model.ngeom) if model.geom(g).name.startswith("wall")],
                         dtype=np.int64)
        of_geom[walls] = n_pedestrians + np.arange(len(walls))
        is_robot = np.zeros(model.ngeom, dtype=bool)
        is_robot[robot_geoms] = True
        return cls(robot_geoms, ped_geoms, ped_bodies, ped_mocap, of_geom, is_robot, walls)


def _root_body_name(model: mujoco.MjModel) -> str:
    """Name (without prefix) of the robot's root body: the first body under `robot/`."""
    for b in range(1, model.nbody):
        name = model.body(b).name
        if name.startswith(ROBOT_PREFIX) and model.body_parentid[b] == 0:
            return name[len(ROBOT_PREFIX):]
    raise ValueError("the scene has no robot body (names starting with 'robot/')")
