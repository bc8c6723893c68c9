"""Regions found from the geometry alone: rooms and corridors cut at doorways (issue #13).

The method is the distance-transform segmentation of Bormann et al., "Room Segmentation: Survey,
Implementation, and Analysis" (ICRA 2016; the ipa_room_segmentation package), on the scene's own
rasters, with scipy and scikit-image building blocks:

1. **Structure raster** (2 cm): the floor raster of the grid, minus every triangle that crosses a
   band of heights just under the top of a door, :data:`WALL_BAND` above the floor. Walls and door
   jambs cross it; door openings (2.1 m) and furniture (desks, chairs, sofas, shelves and cabinets
   up to 2 m) do not. So the free space is the building's rooms without their clutter, as on the
   floor maps Bormann et al. segment, and a gap between two desks is never mistaken for a doorway.
2. **Room cores**: the Euclidean distance of each free pixel to the nearest structure pixel. A
   doorway is a narrow passage between wider spaces: thresholding the distance at ``t`` cuts every
   passage narrower than ``2t``. As in Bormann et al., the threshold is chosen by measurement: of
   the thresholds from :data:`MIN_THRESHOLD` to :data:`MAX_THRESHOLD` m, those that leave the most
   cores of at least :data:`MIN_CORE_AREA`; of those, the middle of the longest run of consecutive
   ones (a doorway cut at its own half-width would be fragile; corridors vanish at large ``t``).
3. **Growing the cores back** (watershed of the negated distance, from the cores, inside the free
   space): every free pixel joins a core; two cores meet at the narrowest place between them, the
   doorway.
4. **Cells**: every traversable lattice cell takes the label of the pixel under it. Pieces of a
   region that the lattice does not connect, and regions of fewer than ``min_cells`` cells, join
   the neighbour they share the most lattice moves with; a region of more than ``max_cells`` cells
   (an open hall) is cut across its longer side into equal strips, each of at most ``max_cells``.
5. **Names**: a watershed segment is a *corridor* when it is narrow and long (its widest point under
   :data:`CORRIDOR_WIDTH`, its area at least three times that squared), a *hall* when it is open (it
   holds a disc of radius :data:`HALL_OPENING` clear of furniture), else a *room*; a region takes the
   kind of most of its cells' segments (the strips of a split hall are halls). Regions are numbered
   within their kind in the order of the task's route (route regions first, from the start), then by
   position.

:func:`auto_regions` returns the cell assignment and the regions as YAML-ready polygons that give
exactly that assignment under the task's region rules (:mod:`distnav.world.regions`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import ndimage

from distnav.config import RegionConfig
from distnav.errors import ConfigError
from distnav.world.grid import RASTER_RES, clip_to_band, rasterize_triangles

WALL_BAND = (2.0, 2.08)
"""Heights above the floor, metres, whose geometry counts as structure (walls), not furniture: just
under the top of a 2.1 m door, above a 2 m bookcase."""
MIN_THRESHOLD, MAX_THRESHOLD, THRESHOLD_STEP = 0.3, 1.5, 0.05
"""The distance thresholds tried for the room cores, metres (a doorway of width w is cut from t = w/2)."""
MIN_CORE_AREA = 0.5
"""A room core smaller than this (square metres) is noise, not a room."""
CORRIDOR_WIDTH = 3.0
"""A region whose widest point is narrower than this (metres), and three times as long, is a corridor."""
HALL_OPENING = 2.0
"""A region that is not a corridor and holds a disc of this radius (metres) clear of furniture is a hall."""
MIN_CELLS, MAX_CELLS = 12, 400
"""Default least and most lattice cells of a region (at the 0.4 m step: about 2 m² and 64 m² of
traversable floor; a region's episodes grow with its cells)."""


@dataclass
class AutoRegions:
    """The segmentation of a world's traversable cells."""

    labels: np.ndarray
    """(C,) int32 region index of each traversable cell."""
    names: list[str]
    kinds: list[str]
    """'room', 'corridor' or 'hall', per region."""
    regions: list[RegionConfig]
    """Polygons (or boxes) that assign exactly ``labels`` under the first-match rule, in that order."""
    threshold: float
    """The distance threshold the cores were cut at, metres."""


# -------------------------------------------------------------------------------------------- 1–3. the raster
def structure_raster(world, band: tuple[float, float] = WALL_BAND) -> np.ndarray:
    """(rows, cols) bool, aligned with the grid's rasters: pixels any triangle crossing ``band`` covers."""
    from distnav.world.scene import load_geometry

    grid = world.grid
    triangles = np.asarray(load_geometry(world.source).triangles, dtype=np.float64)
    walls = np.zeros(grid.floor.shape, dtype=bool)
    flat = clip_to_band(triangles, grid.floor_height + band[0], grid.floor_height + band[1])
    rasterize_triangles((flat - grid.raster_origin) / RASTER_RES, walls)
    return walls


def segment_raster(free: np.ndarray) -> tuple[np.ndarray, float]:
    """Watershed labels (0 outside ``free``, 1… inside) of the free raster, and the threshold used."""
    from skimage.segmentation import watershed

    distance = ndimage.distance_transform_edt(free) * RASTER_RES
    min_px = MIN_CORE_AREA / RASTER_RES**2
    thresholds = np.arange(MIN_THRESHOLD, MAX_THRESHOLD + 1e-9, THRESHOLD_STEP)
    per_threshold = []
    for t in thresholds:
        cores, n = ndimage.label(distance > t)
        per_threshold.append(int(np.sum(np.bincount(cores.ravel())[1:] >= min_px)) if n else 0)
    counts = np.array(per_threshold)
    if counts.max() == 0:  # nothing wider than the smallest threshold: one region
        return ndimage.label(free)[0].astype(np.int32), float(MIN_THRESHOLD)
    best = counts == counts.max()
    runs, start = [], None
    for k, b in enumerate(list(best) + [False]):
        if b and start is None:
            start = k
        elif not b and start is not None:
            runs.append((k - start, start))
            start = None
    length, first = max(runs, key=lambda r: (r[0], -r[1]))
    t = float(thresholds[first + (length - 1) // 2])
    cores, _ = ndimage.label(distance > t)
    sizes = np.bincount(cores.ravel())
    sizes[0] = 0
    keep = np.flatnonzero(sizes >= min_px)
    lookup = np.zeros(len(sizes), dtype=np.int32)  # core label → marker 1… (small cores: none)
    lookup[keep] = np.arange(1, len(keep) + 1)
    markers = lookup[cores]
    return watershed(-distance, markers, mask=free).astype(np.int32), t


# -------------------------------------------------------------------------------------------- 4. cells
def _cell_edges(world) -> tuple[np.ndarray, np.ndarray]:
    """Every forward move between two cells, as (src, dst) arrays."""
    forward = world.grid.forward_cell_neighbours()
    src = np.repeat(np.arange(len(forward)), forward.shape[1])
    dst = forward.ravel()
    keep = dst >= 0
    return src[keep], dst[keep]


def _components(labels: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """(C,) id of each cell's connected piece within its own label."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    same = labels[src] == labels[dst]
    n = len(labels)
    graph = coo_matrix((np.ones(int(same.sum())), (src[same], dst[same])), shape=(n, n))
    return connected_components(graph, directed=False)[1]


def _merge_small(labels: np.ndarray, src: np.ndarray, dst: np.ndarray, min_cells: int) -> np.ndarray:
    """Relabel so that every label is one connected piece of at least ``min_cells`` cells (where the
    graph allows): smaller pieces join the neighbour they share the most moves with, smallest first."""
    while True:
        pieces = _components(labels, src, dst)
        sizes = np.bincount(pieces)
        # the largest piece of each label keeps it; every other piece, and any piece below min_cells, merges
        largest: dict[int, int] = {}
        for piece in np.argsort(-sizes):
            lab = int(labels[np.flatnonzero(pieces == piece)[0]])
            largest.setdefault(lab, piece)
        weak = [p for p in np.argsort(sizes) if largest.get(int(labels[np.flatnonzero(pieces == p)[0]])) != p
                or sizes[p] < min_cells]
        if not weak or len(sizes) == 1:
            return _dense(labels)
        piece = weak[0]
        inside = pieces == piece
        border = inside[src] & ~inside[dst]
        if not border.any():
            return _dense(labels)  # an isolated piece (cannot happen in a connected grid)
        neighbours = np.bincount(labels[dst[border]])
        labels = labels.copy()
        labels[inside] = int(np.argmax(neighbours))


def _dense(labels: np.ndarray) -> np.ndarray:
    """Labels renumbered 0… in order of first appearance."""
    _, first, inverse = np.unique(labels, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))
    return order[inverse].astype(np.int32)


def _split_large(labels: np.ndarray, positions: np.ndarray, max_cells: int) -> np.ndarray:
    """Cut every region of more than ``max_cells`` cells across its longer side into equal strips."""
    labels = labels.copy()
    for region in range(int(labels.max()) + 1):
        cells = np.flatnonzero(labels == region)
        if len(cells) <= max_cells:
            continue
        pieces = int(np.ceil(len(cells) / max_cells))
        xy = positions[cells]
        axis = int(np.argmax(xy.max(axis=0) - xy.min(axis=0)))
        ranks = np.argsort(np.argsort(xy[:, axis], kind="stable"), kind="stable")
        strip = np.minimum(ranks * pieces // len(cells), pieces - 1)
        # Equal-rank strips may cut a lattice line in two: align each cut to one coordinate value.
        coords = xy[:, axis]
        for s in range(1, pieces):
            cut = coords[strip == s].min()
            strip[(coords >= cut - 1e-9) & (strip == s - 1)] = s
        fresh = labels.max() + 1
        for s in range(1, pieces):
            labels[cells[strip == s]] = fresh + s - 1
    return _dense(labels)


# -------------------------------------------------------------------------------------------- 5. names, polygons
def segment_kinds(raster: np.ndarray, clearance: np.ndarray) -> dict[int, str]:
    """The kind of each watershed segment: 'corridor' (its widest point under CORRIDOR_WIDTH, and long:
    area ≥ 3 width²), 'hall' (room for an open disc of radius HALL_OPENING clear of furniture, i.e. of
    the agent's obstacles) or 'room'. ``clearance``: the grid's distance to obstacles, metres."""
    kinds = {}
    for label, window in enumerate(ndimage.find_objects(raster), start=1):
        if window is None:
            continue
        mask = raster[window] == label
        width = 2 * ndimage.distance_transform_edt(np.pad(mask, 1)).max() * RASTER_RES
        if width < CORRIDOR_WIDTH and mask.sum() * RASTER_RES**2 >= 3 * width**2:
            kinds[label] = "corridor"
        else:
            kinds[label] = "hall" if clearance[window][mask].max() >= HALL_OPENING else "room"
    return kinds


def _outline(world, members: np.ndarray, smooth: bool, tolerance: float
             ) -> list[tuple[float, float]] | tuple[float, float, float, float]:
    """The region's cells as an outline on the lattice (a box when they fill one): each cell's lattice square,
    holes filled (and, with ``smooth``, notches one cell wide closed), traced along the squares' edges and
    simplified by ``tolerance`` cells. The caller checks that it still holds exactly the region's cells."""
    from skimage.measure import approximate_polygon, find_contours

    grid = world.grid
    ij = grid.cells[members]
    lo = ij.min(axis=0) - 2  # two empty lattice lines around
    mask = np.zeros(tuple(ij.max(axis=0) - lo + 3), dtype=bool)
    mask[ij[:, 0] - lo[0], ij[:, 1] - lo[1]] = True
    if smooth:
        mask = ndimage.binary_closing(mask, structure=np.ones((3, 3), dtype=bool))
    mask = ndimage.binary_fill_holes(mask)

    def to_xy(i: float, j: float) -> tuple[float, float]:
        return (round(float(grid.origin[0] + (i + lo[0]) * grid.step), 4),
                round(float(grid.origin[1] + (j + lo[1]) * grid.step), 4))

    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if mask[rows[0]: rows[-1] + 1, cols[0]: cols[-1] + 1].all():
        return (*to_xy(rows[0] - 0.5, cols[0] - 0.5), *to_xy(rows[-1] + 0.5, cols[-1] + 0.5))
    # Upsampled ×4, the 0.5 contour runs along the squares' edges (cut by 1/8 of a cell at the corners).
    fine = np.kron(mask, np.ones((4, 4))).astype(float)
    contour = max(find_contours(fine, 0.5), key=len)
    contour = approximate_polygon(contour, tolerance=4 * tolerance)[:-1]
    return [to_xy((r - 1.5) / 4, (c - 1.5) / 4) for r, c in contour]


def _polygon_area(outline) -> float:
    if isinstance(outline, tuple):
        return (outline[2] - outline[0]) * (outline[3] - outline[1])
    x, y = np.asarray(outline).T
    return 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))


def _floor_outlines(world, labels: np.ndarray, raster: np.ndarray, coarse: int = 5) -> list:
    """Each region's outline from the floor it covers (walls excluded, furniture ignored): every free
    pixel of a watershed segment (sampled every ``coarse`` pixels) joins the region of the nearest cell
    of that segment; the region's pixels, notches of tall furniture along the walls closed and holes
    filled, traced and simplified to 5 cm — a rectangular room becomes the box inside its walls, as one
    would draw it by hand."""
    from scipy.spatial import cKDTree
    from skimage.measure import approximate_polygon, find_contours

    grid = world.grid
    sub = raster[::coarse, ::coarse]
    res = RASTER_RES * coarse
    origin = grid.raster_origin + RASTER_RES * 0.5
    px = np.floor((grid.positions - grid.raster_origin) / RASTER_RES).astype(np.int64)
    cell_segment = raster[px[:, 1], px[:, 0]]
    region_px = np.full(sub.shape, -1, dtype=np.int64)
    rows, cols = np.nonzero(sub > 0)
    xy = origin + np.stack([cols, rows], axis=1) * res
    for segment in np.unique(sub[sub > 0]):
        cells = np.flatnonzero(cell_segment == segment)
        here = sub[rows, cols] == segment
        if len(cells) == 0 or not here.any():
            continue
        _, nearest = cKDTree(grid.positions[cells]).query(xy[here])
        region_px[rows[here], cols[here]] = labels[cells[nearest]]
    # Within a quarter step of the cells, the nearest cell of any segment decides: where two regions meet
    # (a doorway) the boundary then runs half-way between their cells, never through one.
    near, nearest = cKDTree(grid.positions).query(xy, distance_upper_bound=grid.step / 4)
    close = np.isfinite(near)
    region_px[rows[close], cols[close]] = labels[nearest[close]]
    owner = np.full(sub.shape, -1, dtype=np.int64)  # the pixels the closing below must not take from a neighbour
    owner[rows[close], cols[close]] = labels[nearest[close]]
    owner = np.pad(owner, 6, constant_values=-1)
    outlines: list[tuple[float, float, float, float] | list[tuple[float, float]]] = []  # a box or a polygon
    for k in range(int(labels.max()) + 1):
        mask = np.pad(region_px == k, 6)
        mask = ndimage.binary_fill_holes(ndimage.binary_closing(mask, np.ones((5, 5), dtype=bool)))  # tall shelves
        mask &= (owner < 0) | (owner == k)
        if not mask.any():
            return []
        contour = max(find_contours(mask.astype(float), 0.5), key=len)
        contour = approximate_polygon(contour, tolerance=0.05 / res)[:-1]
        points = [(round(float(origin[0] + (c - 6) * res), 2), round(float(origin[1] + (r - 6) * res), 2))
                  for r, c in contour]
        xs, ys = sorted({x for x, _ in points}), sorted({y for _, y in points})
        if len(points) == 4 and len(xs) == 2 and len(ys) == 2:
            outlines.append((xs[0], ys[0], xs[1], ys[1]))
        else:
            outlines.append(points)
    return outlines


def region_outlines(world, labels: np.ndarray, names: list[str], raster: np.ndarray | None = None
                    ) -> list[RegionConfig]:
    """Regions (boxes or polygons) that give back ``labels`` exactly under the first-match rule: the simplest
    outlines that do — the floor each region covers (with the watershed ``raster``), else its cells' lattice
    squares — smallest first (an outline inside another's is listed, and so matched, first)."""
    from distnav.world.regions import label_cells

    count = len(names)
    candidates = [] if raster is None else [lambda: _floor_outlines(world, labels, raster)]
    candidates += [lambda smooth=smooth, tol=tol: [_outline(world, np.flatnonzero(labels == k), smooth, tol)
                                                     for k in range(count)]
                   for smooth, tol in ((True, 0.45), (False, 0.45), (False, 0.01))]
    for candidate in candidates:
        outlines = candidate()
        if len(outlines) != count:
            continue
        listing = sorted(range(count), key=lambda k: _polygon_area(outlines[k]))
        regions = [RegionConfig(names[k], box=outlines[k]) if isinstance(outlines[k], tuple)
                   else RegionConfig(names[k], polygon=outlines[k]) for k in listing]
        if np.array_equal(np.array(listing)[label_cells(world.grid.positions, regions)], labels):
            return regions
    raise AssertionError("no outline gives back the segmentation cell for cell")  # the last one always does


def auto_regions(world, min_cells: int = MIN_CELLS, max_cells: int = MAX_CELLS,
                 band: tuple[float, float] = WALL_BAND) -> AutoRegions:
    """Segment ``world``'s traversable cells into regions (see the module docstring)."""
    where = f"{world.task.source or world.task.name}: "
    if min_cells < 1 or max_cells < max(2, min_cells):
        raise ConfigError(f"{where}regions auto: need 1 ≤ min_cells ≤ max_cells, got {min_cells} and {max_cells}")
    grid = world.grid
    if grid.num_cells == 0:
        raise ConfigError(f"{where}regions auto: the scene has no traversable cell to segment")
    free = grid.floor & ~structure_raster(world, band)
    raster, threshold = segment_raster(free)
    positions = grid.positions
    px = np.floor((positions - grid.raster_origin) / RASTER_RES).astype(np.int64)
    labels = raster[px[:, 1], px[:, 0]].astype(np.int64)
    if (labels == 0).any():  # a cell over a structure pixel (a wall thinner than the raster): nearest label
        _, (rows, cols) = ndimage.distance_transform_edt(raster == 0, return_indices=True)
        missing = labels == 0
        labels[missing] = raster[rows[px[missing, 1], px[missing, 0]], cols[px[missing, 1], px[missing, 0]]]
    kind_of = segment_kinds(raster, grid.clearance)
    cell_kind = np.array([kind_of[int(v)] for v in labels])
    src, dst = _cell_edges(world)
    labels = _merge_small(_dense(labels), src, dst, min_cells)
    labels = _split_large(labels, positions, max_cells)
    labels = _merge_small(labels, src, dst, min_cells)

    # Order: regions along the shortest route from the start first, then the rest by position.
    count = int(labels.max()) + 1
    route_cells = world.shortest_route() // grid.num_headings
    first_on_route: dict[int, int] = {}
    for step, cell in enumerate(route_cells):
        first_on_route.setdefault(int(labels[cell]), step)
    centres = np.array([positions[labels == k].mean(axis=0) for k in range(count)])
    order = sorted(range(count), key=lambda k: (k not in first_on_route, first_on_route.get(k, 0),
                                                round(centres[k][1], 1), round(centres[k][0], 1)))
    labels = np.argsort(order)[labels].astype(np.int32)  # renumber in that order
    kinds: list[str] = []
    numbers: dict[str, int] = {}
    names: list[str] = []
    for k in range(count):
        found, votes = np.unique(cell_kind[labels == k], return_counts=True)
        kind = str(found[np.argmax(votes)])
        numbers[kind] = numbers.get(kind, 0) + 1
        kinds.append(kind)
        names.append(f"{kind}_{numbers[kind]}")

    regions = region_outlines(world, labels, names, raster)
    return AutoRegions(labels, names, kinds, regions, threshold)


# -------------------------------------------------------------------------------------------- comparison
def compare_regions(hand: np.ndarray, auto: np.ndarray, hand_names: list[str], auto_names: list[str]) -> dict:
    """How well an automatic segmentation matches hand-drawn regions, cell for cell.

    Per hand region: the IoU with its best-matching automatic region. Per automatic region: the largest
    fraction of its cells inside one hand region; it *straddles* a door when that is under 90 %."""
    per_hand = {}
    for h, name in enumerate(hand_names):
        a_cells = hand == h
        ious = []
        for a in range(len(auto_names)):
            inter = np.sum(a_cells & (auto == a))
            union = np.sum(a_cells | (auto == a))
            ious.append(inter / union if union else 0.0)
        best = int(np.argmax(ious))
        per_hand[name] = {"iou": round(float(ious[best]), 4), "best": auto_names[best]}
    within: dict[str, dict[str, Any]] = {}
    for a, name in enumerate(auto_names):
        cells = auto == a
        counts = np.bincount(hand[cells], minlength=len(hand_names))
        k = int(np.argmax(counts))
        within[name] = {"fraction": round(float(counts[k] / max(cells.sum(), 1)), 4), "in": hand_names[k]}
    straddling = [n for n, v in within.items() if v["fraction"] < 0.9]
    return {"per_hand": per_hand, "within": within, "straddling": straddling}
