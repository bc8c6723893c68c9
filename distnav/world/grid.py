"""The traversable lattice and the pose graph, computed from mesh geometry alone.

Method (it works on any mesh, not only generated ones):

1. Every triangle is clipped to the agent's height band ``[floor + FLOOR_CLEARANCE, floor + height]``
   and its top-down projection is rasterised conservatively (edges and interior) into an obstacle
   raster of ``RASTER_RES`` metres. Thin things count: a 3 cm table top inside the band marks its
   whole footprint; a vertical wall marks the line it stands on.
2. Up-facing triangles within ``FLOOR_TOLERANCE`` of the floor height are rasterised into a floor
   raster (small holes closed), so the lattice stops where the floor stops.
3. The clearance map is the Euclidean distance from each pixel to the nearest obstacle pixel. A
   lattice point is traversable when it has floor under it and clearance greater than the agent's
   radius; a forward move between neighbouring points is allowed when every sample along the
   segment (``RASTER_RES`` apart) is, too — the swept cylinder touches nothing.
4. The lattice has its origin at the task's start and spacing ``step``; only the cells connected
   to the start are kept (islands such as the inside of a closed cabinet are dropped).

Poses are (cell, heading) pairs, indexed ``cell * num_headings + heading``; heading ``h`` points at
angle ``h * turn`` counterclockwise from +x. ``next_pose[pose, action]`` gives the pose after
action 0 (forward), 1 (turn left) or 2 (turn right); ``-1`` where a forward move is blocked.
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from distnav.errors import SceneError

if TYPE_CHECKING:  # trimesh (and scipy, in build_grid) take a second to import; a cached grid needs neither
    import trimesh

FORWARD, LEFT, RIGHT = 0, 1, 2
RASTER_RES = 0.02
"""Resolution of the obstacle and floor rasters, metres per pixel."""
FLOOR_CLEARANCE = 0.1
"""Geometry lower than this above the floor (rugs, thresholds, scan noise) does not block."""
FLOOR_TOLERANCE = 0.1
"""Up-facing faces within this distance of the floor height count as floor."""
FLOOR_HOLE_CLOSING = 0.1
"""Holes in the floor raster narrower than this (metres) are closed (scanned meshes have them)."""
GRID_VERSION = 1
"""Bump when the grid algorithm changes, so cached grids are rebuilt."""


# --------------------------------------------------------------------------------------------
# Rasterisation
# --------------------------------------------------------------------------------------------
def _pow2_buckets(values: np.ndarray) -> np.ndarray:
    return np.maximum(1, 2 ** np.ceil(np.log2(np.maximum(values, 1)))).astype(np.int64)


def _mark(mask: np.ndarray, points: np.ndarray) -> None:
    """Set the pixels of ``mask`` (rows = y, cols = x) containing ``points`` (..., 2) pixel coords."""
    ij = np.floor(points.reshape(-1, 2)).astype(np.int64)
    keep = (ij[:, 0] >= 0) & (ij[:, 0] < mask.shape[1]) & (ij[:, 1] >= 0) & (ij[:, 1] < mask.shape[0])
    mask[ij[keep, 1], ij[keep, 0]] = True


def rasterize_triangles(tris: np.ndarray, mask: np.ndarray) -> None:
    """Conservatively rasterise 2-D triangles into ``mask`` in place.

    tris: (T, 3, 2) float, in pixel coordinates (x = column, y = row; pixel k spans [k, k+1)).
    Edges are sampled every half pixel (so degenerate triangles — walls seen from above — still
    mark their line) and every pixel whose centre lies inside a triangle is marked.
    """
    if len(tris) == 0:
        return
    # Edges, bucketed by sample count so each bucket is one vectorised operation.
    for a, b in ((0, 1), (1, 2), (2, 0)):
        p, q = tris[:, a], tris[:, b]
        counts = _pow2_buckets(np.ceil(np.linalg.norm(q - p, axis=1) * 2.0) + 1)
        for n in np.unique(counts):
            sel = counts == n
            t = np.linspace(0.0, 1.0, int(n) + 1)[None, :, None]
            _mark(mask, p[sel, None] + t * (q[sel, None] - p[sel, None]))
    # Interiors: pixel centres inside the triangle, bucketed by bounding-box size.
    lo = np.floor(tris.min(axis=1)).astype(np.int64)
    hi = np.floor(tris.max(axis=1)).astype(np.int64)
    size = hi - lo + 1
    signed_area2 = (tris[:, 1, 0] - tris[:, 0, 0]) * (tris[:, 2, 1] - tris[:, 0, 1]) - (
        tris[:, 2, 0] - tris[:, 0, 0]
    ) * (tris[:, 1, 1] - tris[:, 0, 1])
    big = (size[:, 0] > 1) & (size[:, 1] > 1) & (np.abs(signed_area2) > 1e-9)
    if not np.any(big):
        return
    bw, bh = _pow2_buckets(size[big, 0]), _pow2_buckets(size[big, 1])
    tris_big, lo_big, orient_big = tris[big], lo[big], np.sign(signed_area2[big])
    for w, h in set(zip(bw.tolist(), bh.tolist())):
        members = np.flatnonzero((bw == w) & (bh == h))
        gx, gy = np.meshgrid(np.arange(w), np.arange(h))
        per_chunk = max(1, 2_000_000 // (w * h))  # bounds the (triangles × pixels) arrays
        for start in range(0, len(members), per_chunk):
            idx = members[start : start + per_chunk]
            cx = lo_big[idx, 0, None] + gx.ravel()[None] + 0.5
            cy = lo_big[idx, 1, None] + gy.ravel()[None] + 0.5
            t = tris_big[idx]
            orient = orient_big[idx, None]
            inside = np.ones(cx.shape, dtype=bool)
            for a, b in ((0, 1), (1, 2), (2, 0)):
                cross = (t[:, b, 0, None] - t[:, a, 0, None]) * (cy - t[:, a, 1, None]) - (
                    t[:, b, 1, None] - t[:, a, 1, None]
                ) * (cx - t[:, a, 0, None])
                inside &= cross * orient >= 0
            _mark(mask, np.stack([cx[inside], cy[inside]], axis=-1))


def clip_to_band(triangles: np.ndarray, z_lo: float, z_hi: float) -> np.ndarray:
    """Clip 3-D triangles to the slab ``z_lo <= z <= z_hi`` and project them to 2-D.

    triangles: (T, 3, 3) float metres. Returns (K, 3, 2): a fan triangulation of each clipped
    (convex) polygon's top-down projection.
    """
    z = triangles[:, :, 2]
    touches = (z.max(axis=1) >= z_lo) & (z.min(axis=1) <= z_hi)
    tri = triangles[touches]
    if len(tri) == 0:
        return np.zeros((0, 3, 2))
    z = tri[:, :, 2]
    inside = (z >= z_lo) & (z <= z_hi)
    points = [tri[:, :, :2]]
    valid = [inside]
    for a, b in ((0, 1), (1, 2), (2, 0)):
        za, zb = tri[:, a, 2], tri[:, b, 2]
        for plane in (z_lo, z_hi):
            denom = zb - za
            with np.errstate(divide="ignore", invalid="ignore"):
                t = (plane - za) / denom
            ok = (np.abs(denom) > 1e-12) & (t > 0) & (t < 1)
            t = np.where(ok, t, 0.0)
            points.append((tri[:, a, :2] + t[:, None] * (tri[:, b, :2] - tri[:, a, :2]))[:, None])
            valid.append(ok[:, None])
    pts = np.concatenate(points, axis=1)  # (T, 9, 2)
    ok = np.concatenate(valid, axis=1)
    count = ok.sum(axis=1)
    pts, ok = pts[count > 0], ok[count > 0]
    # Order each polygon's points by angle around their centroid, invalid points last.
    centre = (pts * ok[..., None]).sum(axis=1) / ok.sum(axis=1)[:, None]
    angle = np.arctan2(pts[..., 1] - centre[:, None, 1], pts[..., 0] - centre[:, None, 0])
    angle = np.where(ok, angle, 10.0)
    order = np.argsort(angle, axis=1)
    pts = np.take_along_axis(pts, order[..., None], axis=1)
    ok = np.take_along_axis(ok, order, axis=1)
    fans = []
    for k in range(pts.shape[1] - 1):
        # Triangle (p0, pk, pk+1); where pk+1 is invalid, fall back to the degenerate (p0, pk, pk)
        # so single points and segments are still rasterised.
        if k == 0:
            nxt = np.where(ok[:, 1, None], pts[:, 1], pts[:, 0])
            fans.append(np.stack([pts[:, 0], pts[:, 0], nxt], axis=1))
            continue
        sel = ok[:, k]
        if not np.any(sel):
            break
        nxt = np.where(ok[sel, k + 1, None], pts[sel, k + 1], pts[sel, k])
        fans.append(np.stack([pts[sel, 0], pts[sel, k], nxt], axis=1))
    return np.concatenate(fans, axis=0)


# --------------------------------------------------------------------------------------------
# The grid
# --------------------------------------------------------------------------------------------
@dataclass
class Grid:
    """Traversable lattice cells and the pose graph over (cell, heading)."""

    origin: np.ndarray
    """(2,) float64: world (x, y) of lattice index (0, 0) — the task's start position."""
    step: float
    """Lattice spacing and forward step, metres."""
    num_headings: int
    """Headings per cell (4 for 90° turns, 8 for 45°)."""
    floor_height: float
    """Floor height, metres (z of the floor surface)."""
    cells: np.ndarray
    """(C, 2) int32 lattice indices (i, j) of traversable cells; position = origin + (i, j)·step."""
    next_pose: np.ndarray
    """(C·num_headings, 3) int32: pose after forward, left, right; −1 for a blocked forward."""
    radius: float
    """Agent radius the grid was computed for, metres."""
    raster_origin: np.ndarray
    """(2,) float64: world (x, y) of the rasters' pixel (0, 0) corner."""
    clearance: np.ndarray
    """(rows, cols) float32: distance to the nearest obstacle in the agent's height band, metres
    (rows = y, RASTER_RES per pixel); 0 on obstacles."""
    floor: np.ndarray
    """(rows, cols) bool: floor raster."""

    @property
    def num_cells(self) -> int:
        return len(self.cells)

    @property
    def num_poses(self) -> int:
        return len(self.cells) * self.num_headings

    @property
    def positions(self) -> np.ndarray:
        """(C, 2) float64 world (x, y) of each cell, metres."""
        return self.origin[None] + self.cells.astype(np.float64) * self.step

    def heading_angle(self, heading: np.ndarray | int) -> np.ndarray | float:
        """Heading index → angle in radians, counterclockwise from +x, in [0, 2π)."""
        return np.asarray(heading) * (2.0 * np.pi / self.num_headings)

    def pose_xyt(self, pose: np.ndarray | int) -> np.ndarray:
        """Pose index (or array) → (..., 3) float64 (x, y, θ) in metres and radians."""
        pose = np.asarray(pose)
        xy = self.positions[pose // self.num_headings]
        theta = self.heading_angle(pose % self.num_headings)
        return np.concatenate([xy, np.asarray(theta)[..., None]], axis=-1)

    @property
    def obstacles(self) -> np.ndarray:
        """(rows, cols) bool: obstacle raster within the agent's height band."""
        return self.clearance <= 0

    def point_is_free(self, xy) -> np.ndarray:
        """Whether the agent's cylinder fits at ``xy`` (..., 2) metres: floor under it, nothing within radius."""
        return _free_at(np.asarray(xy, dtype=np.float64), self.raster_origin, self.floor, self.clearance, self.radius)

    def cell_index(self) -> dict[tuple[int, int], int]:
        return {(int(i), int(j)): c for c, (i, j) in enumerate(self.cells)}

    def nearest_cell(self, xy) -> tuple[int, float]:
        """The traversable cell nearest to ``xy`` (metres) and its distance."""
        d = np.linalg.norm(self.positions - np.asarray(xy, dtype=np.float64)[None], axis=1)
        c = int(np.argmin(d))
        return c, float(d[c])

    def nearest_heading(self, theta: float) -> int:
        return int(np.round(theta / (2.0 * np.pi / self.num_headings))) % self.num_headings

    def forward_cell_neighbours(self) -> np.ndarray:
        """(C, num_headings) int32: the cell a forward move reaches per heading, −1 if blocked."""
        fwd = self.next_pose[:, FORWARD].reshape(self.num_cells, self.num_headings)
        return np.where(fwd >= 0, fwd // self.num_headings, -1)

    def distances_to(self, target_poses: np.ndarray, allowed: np.ndarray | None = None) -> np.ndarray:
        """(num_poses,) int32: fewest actions from each pose to any of ``target_poses``; −1 if none.
        ``allowed`` (num_poses,) bool: only paths through these poses count (None: every pose)."""
        if "_reverse" not in self.__dict__:  # kept: a world answers many such questions (any-goal episodes)
            self.__dict__["_reverse"] = reversed_edges(self.next_pose)
        return bfs_to_targets(self.next_pose, np.asarray(target_poses), allowed, self.__dict__["_reverse"])

    def metres_to(self, target_cells) -> np.ndarray:
        """(C,) float64: the fewest metres from each cell to any of ``target_cells`` along forward moves (a diagonal
        move is √2 steps) — the geodesic distance of habitat-lab's SPL, in which a turn or a blocked move walks no
        distance; inf where no target can be reached."""
        from scipy.sparse import csr_matrix
        from scipy.sparse.csgraph import dijkstra

        if "_cell_moves" not in self.__dict__:  # kept, as distances_to keeps the reversed pose graph
            fwd = self.forward_cell_neighbours()
            src = np.repeat(np.arange(self.num_cells), self.num_headings)
            dst = fwd.ravel()
            src, dst = src[dst >= 0], dst[dst >= 0]
            length = np.linalg.norm(self.positions[dst] - self.positions[src], axis=1)
            # reversed (dst → src), so that a search from the targets measures the way to them
            self.__dict__["_cell_moves"] = csr_matrix((length, (dst, src)), shape=(self.num_cells,) * 2)
        targets = np.unique(np.asarray(target_cells, dtype=np.int64))
        return dijkstra(self.__dict__["_cell_moves"], directed=True, indices=targets, min_only=True)

    def to_arrays(self) -> dict[str, np.ndarray]:
        return {
            "origin": self.origin,
            "step": np.array(self.step),
            "num_headings": np.array(self.num_headings),
            "floor_height": np.array(self.floor_height),
            "cells": self.cells,
            "next_pose": self.next_pose,
            "radius": np.array(self.radius),
            "raster_origin": self.raster_origin,
            "clearance": self.clearance,
            "floor": self.floor,
        }

    @classmethod
    def from_arrays(cls, arrays) -> "Grid":
        return cls(
            origin=np.asarray(arrays["origin"], dtype=np.float64),
            step=float(arrays["step"]),
            num_headings=int(arrays["num_headings"]),
            floor_height=float(arrays["floor_height"]),
            cells=np.asarray(arrays["cells"], dtype=np.int32),
            next_pose=np.asarray(arrays["next_pose"], dtype=np.int32),
            radius=float(arrays["radius"]),
            raster_origin=np.asarray(arrays["raster_origin"], dtype=np.float64),
            clearance=np.asarray(arrays["clearance"], dtype=np.float32),
            floor=np.asarray(arrays["floor"], dtype=bool),
        )


def reversed_edges(next_pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The pose graph reversed, in CSR form: the predecessors of pose p are ``preds[starts[p]:starts[p + 1]]``.

    next_pose: (N, A) int32 with −1 for missing edges. Returns (starts (N + 1,) int64, preds (E,) int64).
    """
    n = len(next_pose)
    src = np.repeat(np.arange(n), next_pose.shape[1])
    dst = next_pose.ravel()
    keep = dst >= 0
    src, dst = src[keep], dst[keep]
    order = np.argsort(dst, kind="stable")
    return np.searchsorted(dst[order], np.arange(n + 1)), src[order]


def _bfs_levels(n: int, seeds: np.ndarray, neighbours: Callable[[np.ndarray], np.ndarray],
                allowed: np.ndarray | None) -> np.ndarray:
    """(n,) int32 BFS levels from ``seeds`` (level 0), −1 where unreached: ``neighbours(frontier)`` gives the poses
    one edge from the frontier (repeats and −1 allowed); only ``allowed`` poses are entered (None: all)."""
    dist = np.full(n, -1, dtype=np.int32)
    frontier = np.unique(np.asarray(seeds, dtype=np.int64))
    dist[frontier] = 0
    level = 0
    while len(frontier):
        level += 1
        found = np.unique(neighbours(frontier))
        found = found[found >= 0]
        found = found[dist[found] < 0]
        if allowed is not None:
            found = found[allowed[found]]
        dist[found] = level
        frontier = found
    return dist


def bfs_from_sources(next_pose: np.ndarray, sources: np.ndarray, allowed: np.ndarray | None = None) -> np.ndarray:
    """Fewest actions from the nearest of ``sources`` to every pose, by BFS on the graph itself (what
    :func:`bfs_to_targets` measures the other way round): (N,) int32, −1 where unreachable. ``allowed`` (N,)
    bool: the poses a path may pass through (None: all; the sources always count)."""
    return _bfs_levels(len(next_pose), sources, lambda frontier: next_pose[frontier].ravel(), allowed)


def bfs_to_targets(next_pose: np.ndarray, targets: np.ndarray, allowed: np.ndarray | None = None,
                   reverse: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Fewest actions from every pose to the nearest target pose, by BFS on the reversed graph.

    next_pose: (N, A) int32 with −1 for missing edges; ``allowed`` (N,) bool: the poses a path may pass
    through (None: all; the targets always count); ``reverse``: :func:`reversed_edges` of ``next_pose``,
    when the caller keeps it. Returns (N,) int32, −1 where unreachable.
    """
    starts, preds = reverse if reverse is not None else reversed_edges(next_pose)

    def predecessors(frontier: np.ndarray) -> np.ndarray:
        # every predecessor of every frontier pose, as one gather over the CSR ranges
        counts = starts[frontier + 1] - starts[frontier]
        total = int(counts.sum())
        offsets = np.repeat(starts[frontier] - (np.cumsum(counts) - counts), counts) + np.arange(total)
        return preds[offsets]

    return _bfs_levels(len(next_pose), targets, predecessors, allowed)


def _free_at(xy: np.ndarray, raster_origin, floor: np.ndarray, clearance: np.ndarray, radius: float) -> np.ndarray:
    """(...,) bool: floor under ``xy`` (..., 2) and clearance greater than ``radius``."""
    px = np.floor((xy - raster_origin) / RASTER_RES).astype(np.int64)
    rows, cols = floor.shape
    inside = (px[..., 0] >= 0) & (px[..., 0] < cols) & (px[..., 1] >= 0) & (px[..., 1] < rows)
    px = np.clip(px, 0, [cols - 1, rows - 1])
    return inside & floor[px[..., 1], px[..., 0]] & (clearance[px[..., 1], px[..., 0]] > radius)


def _heading_deltas(num_headings: int) -> list[tuple[int, int]]:
    deltas = []
    for h in range(num_headings):
        theta = h * 2.0 * np.pi / num_headings
        deltas.append((int(np.round(np.cos(theta))), int(np.round(np.sin(theta)))))
    return deltas


def build_grid(
    mesh: trimesh.Trimesh,
    start_xy,
    step: float,
    radius: float,
    height: float,
    num_headings: int,
    floor_height: float,
) -> Grid:
    """Compute the traversable lattice and pose graph of ``mesh`` (world frame, metres).

    The lattice origin is ``start_xy``; the start must be traversable (the caller checks it).
    """
    from scipy import ndimage

    res = RASTER_RES
    triangles = np.asarray(mesh.triangles, dtype=np.float64)
    margin = radius + step
    lo = triangles.reshape(-1, 3)[:, :2].min(axis=0) - margin
    hi = triangles.reshape(-1, 3)[:, :2].max(axis=0) + margin
    shape = (int(np.ceil((hi[1] - lo[1]) / res)) + 1, int(np.ceil((hi[0] - lo[0]) / res)) + 1)
    if shape[0] * shape[1] > 40_000_000:
        raise SceneError(
            f"the scene spans {hi[0] - lo[0]:.0f} × {hi[1] - lo[1]:.0f} m, too large for a {res} m raster; "
            "check scene.scale (mesh units must become metres)"
        )

    def to_px(xy: np.ndarray) -> np.ndarray:
        return (xy - lo) / res

    obstacles = np.zeros(shape, dtype=bool)
    band = clip_to_band(triangles, floor_height + FLOOR_CLEARANCE, floor_height + height)
    rasterize_triangles(to_px(band), obstacles)

    normals = mesh.face_normals
    centre_z = triangles[:, :, 2].mean(axis=1)
    is_floor = (normals[:, 2] > 0.7) & (np.abs(centre_z - floor_height) <= FLOOR_TOLERANCE)
    floor = np.zeros(shape, dtype=bool)
    rasterize_triangles(to_px(triangles[is_floor][:, :, :2]), floor)
    closing = max(1, int(round(FLOOR_HOLE_CLOSING / res)))
    floor = ndimage.binary_closing(floor, structure=np.ones((closing, closing)), border_value=0) | floor

    clearance = (ndimage.distance_transform_edt(~obstacles) * res).astype(np.float32)

    def free_at(xy: np.ndarray) -> np.ndarray:
        return _free_at(xy, lo, floor, clearance, radius)

    origin = np.asarray(start_xy, dtype=np.float64)
    i_range = np.arange(int(np.floor((lo[0] - origin[0]) / step)), int(np.ceil((hi[0] - origin[0]) / step)) + 1)
    j_range = np.arange(int(np.floor((lo[1] - origin[1]) / step)), int(np.ceil((hi[1] - origin[1]) / step)) + 1)
    ii, jj = np.meshgrid(i_range, j_range, indexing="ij")
    lattice = np.stack([ii.ravel(), jj.ravel()], axis=1)
    points = origin[None] + lattice * step
    free = free_at(points)
    cells = lattice[free]
    index = {(int(i), int(j)): c for c, (i, j) in enumerate(cells)}

    # Forward moves: every sample along the segment must be free (the swept cylinder).
    deltas = _heading_deltas(num_headings)
    move_ok = np.zeros((len(cells), num_headings), dtype=bool)
    target = np.full((len(cells), num_headings), -1, dtype=np.int64)
    for h, (di, dj) in enumerate(deltas):
        for c, (i, j) in enumerate(cells):
            target[c, h] = index.get((int(i) + di, int(j) + dj), -1)
        has = target[:, h] >= 0
        if not np.any(has):
            continue
        length = step * float(np.hypot(di, dj))
        n = int(np.ceil(length / res)) + 1
        t = np.linspace(0.0, 1.0, n)[None, :, None]
        a = origin[None] + cells[has] * step
        b = a + np.array([di, dj]) * step
        move_ok[has, h] = free_at(a[:, None] + t * (b - a)[:, None]).all(axis=1)

    # Keep the component connected to the start (moves are reversible, so cells suffice).
    start_cell = index.get((0, 0))
    keep = np.zeros(len(cells), dtype=bool)
    if start_cell is not None:
        keep[start_cell] = True
        queue = deque([start_cell])
        while queue:
            c = queue.popleft()
            for h in range(num_headings):
                d = target[c, h]
                if move_ok[c, h] and not keep[d]:
                    keep[d] = True
                    queue.append(d)
    new_index = np.full(len(cells), -1, dtype=np.int64)
    new_index[keep] = np.arange(int(keep.sum()))
    cells_kept = cells[keep].astype(np.int32)
    target_kept = np.where(move_ok[keep], new_index[np.maximum(target[keep], 0)], -1)

    num_cells = len(cells_kept)
    poses = np.arange(num_cells * num_headings)
    cell_of, head_of = poses // num_headings, poses % num_headings
    next_pose = np.empty((len(poses), 3), dtype=np.int32)
    fwd_cell = target_kept[cell_of, head_of]
    next_pose[:, FORWARD] = np.where(fwd_cell >= 0, fwd_cell * num_headings + head_of, -1)
    next_pose[:, LEFT] = cell_of * num_headings + (head_of + 1) % num_headings
    next_pose[:, RIGHT] = cell_of * num_headings + (head_of - 1) % num_headings
    return Grid(
        origin=origin,
        step=float(step),
        num_headings=num_headings,
        floor_height=float(floor_height),
        cells=cells_kept,
        next_pose=next_pose,
        radius=float(radius),
        raster_origin=lo,
        clearance=clearance,
        floor=floor,
    )
