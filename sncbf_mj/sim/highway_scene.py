"""Compose the highway with MjSpec: a straight road, the full-size ego car and N traffic
vehicles as mocap boxes.

    geom           contype  conaffinity   touches
    road (plane)   1        1             the ego's wheels and body
    ego            1        3             road, traffic
    vehicle i      2        0             the ego only (traffic never collides with traffic)

Vehicle i is the mocap body `veh{i}` with the box geom `veh{i}/body` (5.0 x 2.0 x 1.5 m,
highway-env's vehicle size); lane markings are visual only. The road runs along +x from
x = -ROAD_BEHIND; its lanes are centred on y = 0.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sncbf_mj.common.paths import asset
from sncbf_mj.sim.scene import ROBOT_PREFIX

VEHICLE_PREFIX = "veh"
VEHICLE_LENGTH = 5.0  # [m]
VEHICLE_WIDTH = 2.0  # [m]
VEHICLE_HEIGHT = 1.5  # [m]
ROAD_BEHIND = 300.0  # [m] road behind the ego's start
ROAD_AHEAD = 2500.0  # [m] road ahead of it (40 s at 40 m/s is 1,600 m)
PARK_Z = -50.0  # [m] height of a vehicle before reset places it


@dataclass(frozen=True)
class HighwaySceneSpec:
    n_vehicles: int = 6
    lanes: int = 4
    lane_width: float = 4.0  # [m]
    timestep: float = 0.01  # [s]
    robot_asset: str = "highway_car.xml"


def vehicle_body_name(i: int) -> str:
    return f"{VEHICLE_PREFIX}{i}"


def build_highway_scene(spec: HighwaySceneSpec) -> mujoco.MjModel:
    if spec.n_vehicles < 0:
        raise ValueError(f"n_vehicles must be >= 0, got {spec.n_vehicles}")
    world = mujoco.MjSpec.from_file(str(asset("arena.xml")))
    world.option.timestep = spec.timestep
    half_width = spec.lanes * spec.lane_width / 2
    length = ROAD_BEHIND + ROAD_AHEAD
    cx = (ROAD_AHEAD - ROAD_BEHIND) / 2
    floor = world.geom("floor")
    floor.size = [length / 2, half_width + 20.0, 0.1]
    floor.pos = [cx, 0.0, 0.0]
    world.camera("top").pos = [0.0, 0.0, 60.0]
    world.worldbody.add_geom(name="asphalt", type=mujoco.mjtGeom.mjGEOM_BOX,
                             size=[length / 2, half_width, 0.005], pos=[cx, 0.0, 0.0],
                             contype=0, conaffinity=0, rgba=[0.3, 0.3, 0.32, 1.0])
    for k in range(spec.lanes + 1):
        y = half_width - k * spec.lane_width
        world.worldbody.add_geom(name=f"marking{k}", type=mujoco.mjtGeom.mjGEOM_BOX,
                                 size=[length / 2, 0.08, 0.006], pos=[cx, y, 0.0],
                                 contype=0, conaffinity=0, rgba=[0.95, 0.95, 0.95, 1.0])
    ego = mujoco.MjSpec.from_file(str(asset(spec.robot_asset)))
    world.attach(ego, prefix=ROBOT_PREFIX, frame=world.worldbody.add_frame())
    size = [VEHICLE_LENGTH / 2, VEHICLE_WIDTH / 2, VEHICLE_HEIGHT / 2]
    for i in range(spec.n_vehicles):
        body = world.worldbody.add_body(name=vehicle_body_name(i), mocap=True,
                                        pos=[10.0 * i, 0.0, PARK_Z])
        hue = 0.35 + 0.5 * ((i * 0.618) % 1.0)
        body.add_geom(name=f"{vehicle_body_name(i)}/body", type=mujoco.mjtGeom.mjGEOM_BOX,
                      size=size, pos=[0.0, 0.0, VEHICLE_HEIGHT / 2], contype=2, conaffinity=0,
                      rgba=[0.2, hue, 0.9 - 0.4 * hue, 1.0])
    return world.compile()


def vehicle_quat(heading: np.ndarray) -> np.ndarray:
    """(N, 4) mocap quaternions (w, x, y, z) of yaw `heading` (N,) [rad]."""
    h = np.asarray(heading) / 2
    return np.stack([np.cos(h), np.zeros_like(h), np.zeros_like(h), np.sin(h)], 1)
