"""A denser view cache for continuous motion: views at finer positions and headings than the lattice's.

Under ``motion="continuous"`` the robot stands anywhere on free floor, facing any way. With ``views="lattice"``
it sees the view of the lattice pose it reads as (distnav.world.motion.nearest_pose): up to half a cell's
diagonal and half a turn off (0.28 m and 45° at 0.4 m and 90°), so a heading that drifted by a few degrees
looks exactly like the one it drifted from. With ``views="dense"`` it sees the nearest pose of a finer
:class:`ViewGrid`: positions at most :data:`SPACING` apart on the lattice's axes, :data:`HEADINGS` headings.
A view is then off by at most half the finer spacing's diagonal and half its angle (0.14 m and 11.25°), and
the drift of a heading shows in what the camera sees.

The grid's points are those within :data:`REACH` lattice steps of a lattice cell (the robot moves on the cells'
connected floor, into nooks between them at most that far) that have free floor within half a spacing (the
robot's own position is free, and the point nearest to it lies within that). A pose with no point near it (a
nook the lattice never reached) falls back to its lattice view. The views are rendered once into an observation
cache file of their own (distnav.world.cache, the same format), beside the lattice's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from distnav.world.grid import RASTER_RES, Grid

SPACING = 0.2
"""The finer positions' spacing at most, metres: a lattice step is split into the fewest equal parts no longer
(two at the built-in tasks' 0.4 m, five at the real task's 1 m), so the finer points include the lattice's."""
HEADINGS = 16
"""Headings of the finer views (22.5° apart: a view at most 11.25° off the true heading)."""
REACH = 2
"""Lattice steps (in each axis) from a cell within which the finer points lie: the robot moves on the cells'
connected floor but may slide into a nook between them, as far as nearest_pose looks (two rings)."""


@dataclass
class ViewGrid:
    """The finer poses of a grid: ``points`` (P, 2) metres, each with :attr:`headings` headings; view index
    ``p · headings + h`` is point p facing ``h · 2π / headings``."""

    origin: np.ndarray
    """(2,) the lattice's origin, a point of the finer grid too."""
    spacing: float
    headings: int
    lo: np.ndarray
    """(2,) the finer (i, j) of ``table[0, 0]``."""
    table: np.ndarray
    """(ni, nj) int64: finer (i, j) − lo → point index, −1 where there is none."""
    points: np.ndarray

    @classmethod
    def of(cls, grid: Grid, spacing: float = SPACING, headings: int = HEADINGS) -> "ViewGrid":
        """The finer poses of ``grid`` (see the module docstring)."""
        subdivision = max(1, math.ceil(grid.step / spacing - 1e-9))
        spacing = grid.step / subdivision
        centres = grid.cells.astype(np.int64) * subdivision  # lattice cells in finer indices
        reach = REACH * subdivision
        lo = centres.min(axis=0) - reach
        shape = tuple(centres.max(axis=0) + reach - lo + 1)
        near = np.zeros(shape, dtype=bool)  # within REACH lattice steps (in each axis) of a cell
        for di in range(-reach, reach + 1):
            for dj in range(-reach, reach + 1):
                near[centres[:, 0] + di - lo[0], centres[:, 1] + dj - lo[1]] = True
        ij = np.argwhere(near) + lo
        xy = grid.origin[None] + ij * spacing
        keep = _free_within(grid, xy, spacing / 2)
        table = np.full(shape, -1, dtype=np.int64)
        kept = ij[keep] - lo
        table[kept[:, 0], kept[:, 1]] = np.arange(len(kept))
        return cls(np.asarray(grid.origin, dtype=np.float64), float(spacing), int(headings), lo, table, xy[keep])

    @property
    def num_views(self) -> int:
        return len(self.points) * self.headings

    def poses_xyt(self) -> np.ndarray:
        """(num_views, 3) float64 (x, y, θ) of every view, in view-index order."""
        theta = np.arange(self.headings) * (2.0 * np.pi / self.headings)
        xy = np.repeat(self.points, self.headings, axis=0)
        return np.concatenate([xy, np.tile(theta, len(self.points))[:, None]], axis=1)

    def view(self, x: float, y: float, theta: float) -> int:
        """The view nearest to the pose (x, y, θ): its index, or −1 where no point is near. Scalar Python:
        continuous motion asks this of every env at every step."""
        i = round((x - float(self.origin[0])) / self.spacing) - int(self.lo[0])
        j = round((y - float(self.origin[1])) / self.spacing) - int(self.lo[1])
        ni, nj = self.table.shape
        if not (0 <= i < ni and 0 <= j < nj):
            return -1
        point = int(self.table[i, j])
        if point < 0:
            return -1
        return point * self.headings + round(theta / (2.0 * math.pi / self.headings)) % self.headings

    def error_bounds(self) -> tuple[float, float]:
        """(metres, degrees): how far a view found by :meth:`view` may lie from the pose asked for."""
        return self.spacing * math.sqrt(2.0) / 2.0, 180.0 / self.headings


def _free_within(grid: Grid, xy: np.ndarray, half: float) -> np.ndarray:
    """(n,) whether the square of half-side ``half`` around each point of ``xy`` (n, 2) holds a free raster
    pixel (floor, and the robot's radius clear of obstacles): a summed-area table of the free raster."""
    free = (grid.floor & (grid.clearance > grid.radius)).astype(np.int64)
    rows, cols = free.shape
    summed = np.zeros((rows + 1, cols + 1), dtype=np.int64)
    summed[1:, 1:] = free.cumsum(axis=0).cumsum(axis=1)
    col = (xy[:, 0] - grid.raster_origin[0]) / RASTER_RES
    row = (xy[:, 1] - grid.raster_origin[1]) / RASTER_RES
    k = half / RASTER_RES
    c0 = np.clip(np.floor(col - k), 0, cols).astype(np.int64)
    c1 = np.clip(np.ceil(col + k), 0, cols).astype(np.int64)
    r0 = np.clip(np.floor(row - k), 0, rows).astype(np.int64)
    r1 = np.clip(np.ceil(row + k), 0, rows).astype(np.int64)
    count = summed[r1, c1] - summed[r0, c1] - summed[r1, c0] + summed[r0, c0]
    return count > 0
