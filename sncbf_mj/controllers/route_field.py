"""A global route around the crowd: the detour a cost-to-go field adds to the goal distance.

    field = RouteField(RouteFieldConfig(resolution=0.15))
    field.build(robot_xy, goal, centres, velocities, clearance=0.6)
    excess = field.excess(points)        # (l,) [m], 0 where the straight way is free

The SN-CBF ranking prefers the candidate nearest the goal; among a dense crowd the
straight way can be jammed for longer than the episode, while a way round it is free.
Each control step this module builds a grid over the robot, the goal and a margin
around them, prices every cell by the sensed obstacles (their current discs and where
constant velocity puts them over the next few seconds), and runs Dijkstra from the goal
over the 8-connected grid (scipy.sparse.csgraph). The field's *excess* over the same
grid's obstacle-free distance is then added to each candidate's goal distance: 0 in free
space (the ranking is then the paper's), the extra metres of the cheapest way round
where the crowd is in the way. Only sensed positions and velocities enter; how the
obstacles really move stays unknown.

Cell price: 1 per metre, plus `crowd_cost` per metre inside any obstacle disc grown by
`clearance` (the robot's and obstacle's radii: contact), falling linearly to 0 over
`inflation` metres beyond it; predicted discs `lookahead` s ahead count with the same
price. Prices are finite, so every cell stays reachable.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from sncbf_mj.common.validation import check_real

SQRT2 = float(np.sqrt(2.0))
NEIGHBOURS = ((1, 0, 1.0), (0, 1, 1.0), (1, 1, SQRT2), (1, -1, SQRT2))
"""(di, dj, length in cells): each undirected 8-connected edge once."""


@dataclass(frozen=True)
class RouteFieldConfig:
    resolution: float = 0.15
    """[m] cell size."""
    margin: float = 3.0
    """[m] the grid covers the robot and the goal and this much around them."""
    crowd_cost: float = 10.0
    """Extra price per metre inside a grown obstacle disc (1 m through one counts 1 + this)."""
    inflation: float = 0.5
    """[m] beyond the grown disc the extra price falls linearly to 0 over this distance."""
    lookahead: float = 2.0
    """[s] obstacles are also priced where constant velocity puts them up to this far
    ahead, every `lookahead_step` s (0: their current discs only)."""
    lookahead_step: float = 0.5
    """[s] spacing of the predicted discs."""
    sensing_radius: float = 0.0
    """[m] only obstacles within this distance of the robot are priced, as a robot
    senses the crowd near it (0: every obstacle on the grid)."""

    def __post_init__(self):
        check_real("RouteFieldConfig.resolution", self.resolution, low=0.01, high=1.0)
        check_real("RouteFieldConfig.margin", self.margin, low=0.0)
        check_real("RouteFieldConfig.crowd_cost", self.crowd_cost, low=0.0)
        check_real("RouteFieldConfig.inflation", self.inflation, low=0.0)
        check_real("RouteFieldConfig.lookahead", self.lookahead, low=0.0)
        check_real("RouteFieldConfig.lookahead_step", self.lookahead_step, low=0.0, low_open=True)
        check_real("RouteFieldConfig.sensing_radius", self.sensing_radius, low=0.0)


def octile(dx: np.ndarray, dy: np.ndarray) -> np.ndarray:
    """The 8-connected grid's obstacle-free distance for offsets dx, dy (same units)."""
    ax, ay = np.abs(dx), np.abs(dy)
    return np.maximum(ax, ay) + (SQRT2 - 1.0) * np.minimum(ax, ay)


class RouteField:
    def __init__(self, config: RouteFieldConfig = RouteFieldConfig()):
        self.config = config
        self.origin = None  # (2,) [m] the centre of cell (0, 0)
        self.excess_grid = None  # (nx, ny) [m]
        self._structures = {}  # grid shape -> its graph's structure (see `structure`)

    def prices(self, xs: np.ndarray, ys: np.ndarray, centres: np.ndarray,
               velocities: np.ndarray, clearance: float) -> np.ndarray:
        """(nx, ny) extra price per metre of each cell (see the module docstring)."""
        c = self.config
        steps = int(np.floor(c.lookahead / c.lookahead_step + 1e-9)) if c.lookahead else 0
        discs = np.concatenate([centres + k * c.lookahead_step * velocities
                                for k in range(steps + 1)]) if len(centres) else centres
        price = np.zeros((len(xs), len(ys)))
        reach = clearance + c.inflation
        for p in discs:  # only the cells within reach of each disc
            i0, i1 = np.searchsorted(xs, [p[0] - reach, p[0] + reach])
            j0, j1 = np.searchsorted(ys, [p[1] - reach, p[1] + reach])
            if i0 >= i1 or j0 >= j1:
                continue
            d = np.hypot(xs[i0:i1, None] - p[0], ys[None, j0:j1] - p[1])
            if c.inflation > 0:
                fall = np.clip(1.0 - (d - clearance) / c.inflation, 0.0, 1.0)
            else:
                fall = (d <= clearance).astype(float)
            price[i0:i1, j0:j1] = np.maximum(price[i0:i1, j0:j1], c.crowd_cost * fall)
        return price

    def build(self, robot_xy: np.ndarray, goal: np.ndarray, centres: np.ndarray,
              velocities: np.ndarray, clearance: float) -> None:
        """The field for this step: robot_xy, goal (2,) [m]; obstacles' centres and
        velocities (P, 2) [m, m/s]; clearance [m]: the centre distance of contact."""
        c = self.config
        lo = np.minimum(robot_xy, goal) - c.margin
        hi = np.maximum(robot_xy, goal) + c.margin
        n = np.maximum(np.ceil((hi - lo) / c.resolution).astype(int) + 1, 2)
        xs = lo[0] + c.resolution * np.arange(n[0])
        ys = lo[1] + c.resolution * np.arange(n[1])
        centres = np.asarray(centres, float).reshape(-1, 2)
        velocities = np.asarray(velocities, float).reshape(-1, 2)
        if c.sensing_radius:
            sensed = np.sum((centres - robot_xy) ** 2, axis=1) <= c.sensing_radius ** 2
            centres, velocities = centres[sensed], velocities[sensed]
        price = 1.0 + self.prices(xs, ys, centres, velocities, clearance)
        index, indices, indptr, order, pairs = self.structure(tuple(n))
        weights = np.concatenate([0.5 * (price[a].ravel() + price[b].ravel()) * length
                                  for a, b, length in pairs]) * c.resolution
        graph = csr_matrix((np.concatenate([weights, weights])[order], indices, indptr),
                           shape=(index.size, index.size))
        gi = int(round((goal[0] - lo[0]) / c.resolution))
        gj = int(round((goal[1] - lo[1]) / c.resolution))
        to_goal = dijkstra(graph, indices=index[gi, gj]).reshape(n[0], n[1])
        free = octile(xs[:, None] - xs[gi], ys[None, :] - ys[gj])
        self.origin, self.excess_grid = lo, np.maximum(to_goal - free, 0.0)

    def structure(self, shape: tuple[int, int]):
        """The 8-connected graph of a grid of `shape` cells, cached per shape: (cell
        index (nx, ny), CSR indices, CSR indptr, the CSR order of the edge list [forward
        edges, then the same reversed], and per neighbour offset the (slice a, slice b,
        length in cells) of its edges a -> b)."""
        if shape not in self._structures:
            nx, ny = shape
            index = np.arange(nx * ny).reshape(nx, ny)
            pairs, heads, tails = [], [], []
            for di, dj, length in NEIGHBOURS:
                a = (slice(max(0, -di), nx - max(0, di)), slice(max(0, -dj), ny - max(0, dj)))
                b = (slice(max(0, di), nx + min(0, di)), slice(max(0, dj), ny + min(0, dj)))
                pairs.append((a, b, length))
                heads.append(index[a].ravel())
                tails.append(index[b].ravel())
            rows = np.concatenate(heads + tails)
            cols = np.concatenate(tails + heads)
            order = np.lexsort((cols, rows))  # CSR: by row, then column
            indptr = np.searchsorted(rows[order], np.arange(nx * ny + 1))
            if len(self._structures) >= 8:
                self._structures.pop(next(iter(self._structures)))
            self._structures[shape] = (index, cols[order], indptr, order, pairs)
        return self._structures[shape]

    def excess(self, points: torch.Tensor) -> torch.Tensor:
        """(l,) [m] the field's excess at points (l, 2), bilinear between cell centres;
        points off the grid take its nearest edge's value."""
        if self.excess_grid is None:
            raise ValueError("RouteField.excess before build(): build the field for this step first")
        c, grid = self.config, self.excess_grid
        p = (points.detach().double().numpy() - self.origin) / c.resolution
        p[:, 0] = np.clip(p[:, 0], 0.0, grid.shape[0] - 1.0)
        p[:, 1] = np.clip(p[:, 1], 0.0, grid.shape[1] - 1.0)
        i = np.minimum(np.floor(p[:, 0]).astype(int), grid.shape[0] - 2)
        j = np.minimum(np.floor(p[:, 1]).astype(int), grid.shape[1] - 2)
        u, v = p[:, 0] - i, p[:, 1] - j
        value = ((1 - u) * (1 - v) * grid[i, j] + u * (1 - v) * grid[i + 1, j]
                 + (1 - u) * v * grid[i, j + 1] + u * v * grid[i + 1, j + 1])
        return torch.as_tensor(value, dtype=points.dtype)
