"""The physics wrapper: owns MjModel/MjData, name lookups, substeps and contact scans.

One control step = `n_substeps` calls of `mj_step`. Before every substep the mocap
pedestrians advance along their (constant over the control period) velocities, so
contacts are continuous in time. After every substep the contact list is scanned for
robot-pedestrian pairs: a collision is a MuJoCo contact, nothing else.

`mj_step` computes contacts and geom poses in the same forward pass, before it
integrates, so after a substep `data.contact` and `data.geom_xpos` describe the same
poses (the test suite cross-checks them with python-fcl).

Speed: pedestrians far from the robot cannot touch it within one control period, so
their collision bits are switched off for that period ("contact culling"). This keeps
MuJoCo's collision pipeline from sorting hundreds of irrelevant bodies. Culling never
changes which contacts are found: a pedestrian keeps its bits when it could come
within reach of the robot during the period, with a safety factor of 2.
"""
from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from sncbf_mj.sim.scene import PEDESTRIAN_PREFIX, SceneIndex

ROBOT_SPEED_GAIN_BOUND = 5.0
"""[m/s] culling's bound on how much speed the robot can gain within one control period
(from actuators or contact pushes), on top of its speed at the period's start."""
CLEARANCE_CAP = 3.0
"""[m] geometric clearances beyond this are reported as this value."""


@dataclass(frozen=True)
class Contact:
    """One robot-pedestrian contact."""

    pedestrian: int
    """Index of the pedestrian."""
    time: float
    """[s] simulation time of the substep at whose start the geometry overlapped."""
    substep: int
    """Global physics step counter at that time."""
    contact_depth: float
    """[m] MuJoCo's contact distance (mjContact.dist; negative = overlap): the depth its
    collision detector reports, which for capsule-box pairs can be up to 62 mm shallower
    than the true geometric penetration (checked against python-fcl). Use it as evidence
    of contact, not as a measurement; StepInfo.clearance is the geometric separation."""


def n_substeps_for(control_dt: float, timestep: float) -> int:
    """Whole number of physics steps in one control period, or ValueError."""
    if control_dt <= 0 or timestep <= 0:
        raise ValueError(f"control_dt and timestep must be > 0, got {control_dt}, {timestep}")
    n = round(control_dt / timestep)
    if n < 1 or abs(n * timestep - control_dt) > 1e-9 * max(1.0, control_dt):
        raise ValueError(
            f"control_dt={control_dt} s is not a whole number of physics steps of "
            f"{timestep} s; choose control_dt as a multiple of the timestep")
    return n


class Physics:
    """MjModel + MjData of one scene, stepped a control period at a time."""

    def __init__(self, model: mujoco.MjModel, n_pedestrians: int, control_dt: float,
                 robot_reach: float, cull_contacts: bool = True,
                 obstacle_prefix: str = PEDESTRIAN_PREFIX):
        """`robot_reach` [m]: radius of a disc around the robot's root that bounds it;
        obstacle i is the mocap body `{obstacle_prefix}{i}` (sim.scene.SceneIndex)."""
        self.model = model
        self.data = mujoco.MjData(model)
        self.index = SceneIndex.from_model(model, n_pedestrians, obstacle_prefix)
        self.n_pedestrians = n_pedestrians
        self.control_dt = control_dt
        self.n_substeps = n_substeps_for(control_dt, model.opt.timestep)
        self.dt = model.opt.timestep
        self.robot_reach = robot_reach
        self.cull_contacts = cull_contacts
        self.step_count = 0
        idx = self.index
        self._ped_contype = model.geom_contype[idx.pedestrian_geoms].copy()
        self._ped_body_contype = model.body_contype[idx.pedestrian_bodies].copy()
        self._mocap = idx.pedestrian_mocap
        self._is_obstacle_geom = idx.pedestrian_of_geom >= 0
        """(ngeom,) bool: pedestrian and wall geoms (a contact without one is not a collision)."""

    # -- pedestrians ---------------------------------------------------------------
    def pedestrian_xy(self) -> np.ndarray:
        """(N, 2) pedestrian positions [m] (a copy)."""
        return self.data.mocap_pos[self._mocap, :2].copy()

    def set_pedestrian_xy(self, xy: np.ndarray) -> None:
        self.data.mocap_pos[self._mocap, :2] = xy
        self.data.mocap_pos[self._mocap, 2] = 0.0

    # -- stepping ------------------------------------------------------------------
    def step(self, pedestrian_velocity: np.ndarray, robot_xy: np.ndarray,
             robot_speed: float = 0.0) -> list[Contact]:
        """Advance one control period; ctrl must already be set.

        pedestrian_velocity: (N, 2) [m/s], held for the whole period.
        robot_xy: (2,) robot position at the start of the period (for culling).
        robot_speed: [m/s] its planar speed then (culling adds it to a speed-change
        margin, so a fast robot never outruns the cull radius).
        Returns every robot-obstacle (pedestrian or wall) contact found at any substep.

        Substep j puts pedestrian i at start_i + (j + 1) * dt * v_i. Culled pedestrians
        are moved only once, to the same end point: nothing can touch them in between.
        """
        m, d = self.model, self.data
        n = self.n_pedestrians
        start = d.mocap_pos[self._mocap, :2].copy() if n else None
        step = pedestrian_velocity * self.dt if n else None
        if n and self.cull_contacts:
            near = self._cull(pedestrian_velocity, robot_xy, robot_speed)
            moving = self._mocap[near]
            start_m, step_m = start[near], step[near]
        else:
            moving, start_m, step_m = self._mocap, start, step
        move = n > 0 and len(moving) > 0
        scan = move or len(self.index.wall_geoms) > 0
        contacts: list[Contact] = []
        last = self.n_substeps - 1
        for j in range(self.n_substeps):
            if n and j == last:
                # every pedestrian, culled ones too, at its end point for the last
                # collision pass, whose geometry clearance() measures (culled ones have
                # no collision bits, so this changes no contact)
                d.mocap_pos[self._mocap, :2] = start + self.n_substeps * step
            elif move:
                d.mocap_pos[moving, :2] = start_m + (j + 1) * step_m
            time = d.time
            mujoco.mj_step(m, d)
            if scan and d.ncon:
                self._scan_contacts(time, contacts)
            self.step_count += 1
        if n:
            d.mocap_pos[self._mocap, :2] = start + self.n_substeps * step
        return contacts

    def _robot_contact_obstacles(self) -> np.ndarray:
        """(ncon,) obstacle index touched by the robot in each current contact, -1 for
        contacts that are not robot-obstacle pairs."""
        pair = self.data.contact.geom  # (ncon, 2) geom ids
        ped = self.index.pedestrian_of_geom[pair]  # (ncon, 2), -1 where not a pedestrian
        if ped.max() < 0:
            return np.full(len(pair), -1)
        robot = self.index.is_robot_geom[pair]
        return np.where(robot[:, 0], ped[:, 1], np.where(robot[:, 1], ped[:, 0], -1))

    def _scan_contacts(self, time: float, out: list[Contact]) -> None:
        if not self._is_obstacle_geom[self.data.contact.geom].any():
            return  # only the robot's own contacts (wheels on the floor): the usual substep
        hit = self._robot_contact_obstacles()
        dist = self.data.contact.dist
        for k in np.flatnonzero(hit >= 0):
            out.append(Contact(int(hit[k]), float(time), self.step_count, float(dist[k])))

    def touching(self, obstacle: int) -> bool:
        """Whether the current contact list has a robot contact with `obstacle`."""
        if self.data.ncon == 0:
            return False
        return bool(np.any(self._robot_contact_obstacles() == obstacle))

    def clearance(self, robot_xy: np.ndarray, cap: float = CLEARANCE_CAP) -> float:
        """[m] smallest signed distance between the robot's collision geoms and any
        obstacle's (negative: penetration), from the geometry (mj_geomDistance) at the
        last substep's collision pass; `cap` when every obstacle is farther than that.

        Exact and independent of culling: pairs are visited in order of a lower bound on
        their distance (centre distance minus both bounding radii), and the visit stops
        once the bound reaches the best distance found, so only pairs that can be nearest
        are measured."""
        m, d, idx = self.model, self.data, self.index
        geoms = idx.wall_geoms  # walls: always candidates (they are long)
        if self.n_pedestrians:
            xy = d.mocap_pos[self._mocap, :2]
            reach = self.robot_reach + m.geom_rbound[idx.pedestrian_geoms] + cap
            diff = xy - robot_xy
            near = np.einsum("ij,ij->i", diff, diff) <= reach * reach
            geoms = np.concatenate([geoms, idx.pedestrian_geoms[near]]).astype(int)
        if len(geoms) == 0:
            return float(cap)
        robot = np.asarray(idx.robot_geoms, dtype=int)
        gap = d.geom_xpos[geoms][:, None, :] - d.geom_xpos[robot][None, :, :]
        bound = (np.sqrt(np.einsum("ijk,ijk->ij", gap, gap))
                 - m.geom_rbound[geoms][:, None] - m.geom_rbound[robot][None, :])
        order = np.argsort(bound, axis=None, kind="stable")
        best = cap
        for k in order:
            i, r = divmod(int(k), len(robot))
            if bound[i, r] >= best:
                break
            best = min(best, mujoco.mj_geomDistance(m, d, int(robot[r]), int(geoms[i]), cap, None))
        return float(best)

    def _cull(self, velocity: np.ndarray, robot_xy: np.ndarray, robot_speed: float) -> np.ndarray:
        """Switch off collision bits of pedestrians that cannot reach the robot.

        Returns the (N,) bool mask of pedestrians that keep their bits."""
        m, idx = self.model, self.index
        ped_xy = self.data.mocap_pos[self._mocap, :2]
        # the robot's speed now plus a generous bound on how much it can gain in a period
        max_robot_speed = abs(robot_speed) + ROBOT_SPEED_GAIN_BOUND
        ped_speed = np.sqrt(np.einsum("ij,ij->i", velocity, velocity))
        radius = m.geom_rbound[idx.pedestrian_geoms]
        reach = radius + self.robot_reach + 2.0 * self.control_dt * (ped_speed + max_robot_speed)
        diff = ped_xy - robot_xy
        near = np.einsum("ij,ij->i", diff, diff) <= reach * reach
        m.geom_contype[idx.pedestrian_geoms] = np.where(near, self._ped_contype, 0)
        m.body_contype[idx.pedestrian_bodies] = np.where(near, self._ped_body_contype, 0)
        return near

    def uncull(self) -> None:
        """Restore every pedestrian's collision bits (e.g. before an analysis pass)."""
        idx = self.index
        self.model.geom_contype[idx.pedestrian_geoms] = self._ped_contype
        self.model.body_contype[idx.pedestrian_bodies] = self._ped_body_contype

    # -- state ---------------------------------------------------------------------
    def get_state(self) -> np.ndarray:
        """Full MuJoCo integration state (qpos, qvel, act, mocap, ctrl, time ...)."""
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        state = np.empty(mujoco.mj_stateSize(self.model, spec))
        mujoco.mj_getState(self.model, self.data, state, spec)
        return state

    def set_state(self, state: np.ndarray) -> None:
        """Restore a state; every obstacle's collision bits are on again first, so the
        contact list mj_forward leaves is complete (whatever the last period culled)."""
        self.uncull()
        spec = mujoco.mjtState.mjSTATE_INTEGRATION
        mujoco.mj_setState(self.model, self.data, state, spec)
        mujoco.mj_forward(self.model, self.data)
