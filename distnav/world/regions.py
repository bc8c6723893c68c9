"""Region labels of traversable cells, and each region's exit.

Rules (also in docs/tasks.md, 'Regions found from the geometry'):

* A cell belongs to the first region, in the task's order, whose box or polygon contains it
  (overlaps resolve by precedence). A traversable cell inside no region (a doorway between two
  boxes, a niche) joins the region whose outline is nearest; a region left with no cell is an error.
* Each region's *next* region is where a shortest way to the goal leaves it: over all cells just
  outside the region, reachable by one forward move, the one with the smallest geodesic distance
  to the goal. The region's exit cells are its cells one forward move from that next region. For
  the region holding the goal, the exit is the goal cell. Along a task's route (start room →
  corridor → goal room) this is exactly "the cells adjacent to the next region along the route".
"""

from __future__ import annotations

import numpy as np
from matplotlib.path import Path as PolygonPath

from distnav.config import RegionConfig
from distnav.errors import ConfigError


def _distance_to_outline(points: np.ndarray, corners: list[tuple[float, float]]) -> np.ndarray:
    """(P,) distance from points (P, 2) to the closed polyline ``corners``."""
    poly = np.asarray(corners, dtype=np.float64)
    a, b = poly, np.roll(poly, -1, axis=0)
    ab = b - a
    t = np.clip(((points[:, None] - a[None]) * ab[None]).sum(-1) / np.maximum((ab * ab).sum(-1), 1e-12), 0, 1)
    closest = a[None] + t[..., None] * ab[None]
    return np.linalg.norm(points[:, None] - closest, axis=-1).min(axis=1)


def label_cells(positions: np.ndarray, regions: list[RegionConfig], where: str = "") -> np.ndarray:
    """(C,) int32 region index for each cell position (C, 2) metres. See the module rules."""
    labels = np.full(len(positions), -1, dtype=np.int32)
    for k, region in enumerate(regions):
        inside = PolygonPath(region.corners).contains_points(positions, radius=1e-9)
        labels[(labels < 0) & inside] = k
    orphans = np.flatnonzero(labels < 0)
    if len(orphans):
        dist = np.stack([_distance_to_outline(positions[orphans], r.corners) for r in regions], axis=1)
        labels[orphans] = np.argmin(dist, axis=1)
    counts = np.bincount(labels, minlength=len(regions))
    for k, region in enumerate(regions):
        if counts[k] == 0:
            raise ConfigError(
                f"{where}regions: region '{region.name}' contains no traversable cell "
                "(check its box/polygon against the scene, or whether furniture fills it)"
            )
    return labels


def cell_distances(forward_cells: np.ndarray, targets: np.ndarray) -> np.ndarray:
    """(C,) int32 fewest forward moves from each cell to any target cell (turns not counted); −1 if none.

    forward_cells: (C, num_headings) int32, the cell a forward move reaches, −1 if blocked.
    Moves are reversible, so a BFS from the targets over forward edges suffices.
    """
    dist = np.full(len(forward_cells), -1, dtype=np.int32)
    frontier = np.unique(np.asarray(targets))
    dist[frontier] = 0
    level = 0
    while len(frontier):
        level += 1
        nbrs = forward_cells[frontier].ravel()
        nbrs = np.unique(nbrs[nbrs >= 0])
        nbrs = nbrs[dist[nbrs] < 0]
        dist[nbrs] = level
        frontier = nbrs
    return dist


def region_exits(
    labels: np.ndarray, forward_cells: np.ndarray, goal_cell: int, num_regions: int
) -> tuple[list[np.ndarray], list[int]]:
    """Exit cells of every region and its next region (−1 for the goal's region).

    labels: (C,) region index per cell; forward_cells: (C, H) as in :func:`cell_distances`.
    Returns (exits, next_region): exits[k] is an int array of cell indices.
    """
    to_goal = cell_distances(forward_cells, np.array([goal_cell]))
    exits: list[np.ndarray] = []
    next_region: list[int] = []
    src = np.repeat(np.arange(len(forward_cells)), forward_cells.shape[1])
    dst = forward_cells.ravel()
    edge = dst >= 0
    src, dst = src[edge], dst[edge]
    crossing = labels[src] != labels[dst]
    for k in range(num_regions):
        if labels[goal_cell] == k:
            exits.append(np.array([goal_cell]))
            next_region.append(-1)
            continue
        out = crossing & (labels[src] == k) & (to_goal[dst] >= 0)
        if not np.any(out):
            exits.append(np.zeros(0, dtype=np.int64))
            next_region.append(-1)
            continue
        best = dst[out][np.argmin(to_goal[dst[out]])]
        nxt = int(labels[best])
        exit_cells = np.unique(src[out & (labels[dst] == nxt)])
        exits.append(exit_cells)
        next_region.append(nxt)
    return exits, next_region
