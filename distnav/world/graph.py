"""The region graph: regions as nodes, the doors between them as edges, with geodesic lengths.

Built from a world's lattice and region labels alone (no layout needed, so a user's mesh gets one too):

* A *door* joins two regions a and b: a connected set of *boundary cells* — cells of a one forward move
  from a cell of b, and those cells of b — grouped by lattice adjacency (a wall between two doors of the
  same pair of rooms splits them). A procedural layout's door or opening is one door; two rooms joined
  by two doors get two edges. ``cells[i]`` of a door are its cells in ``regions[i]``.
* *Crossing* a door from region r means reaching its cells on the far side (the region-episode target
  ``past-exit``); a head acting in r is told the door's *target pose*: the far-side cell nearest to their
  centroid, facing the crossing direction (the heading most forward moves across it take), in the global
  frame — the paper's goal input, pointed at the door.
* ``lengths[r][i][j]``: fewest actions, inside region r (its poses and the far side's), from standing on
  r's cells of door i (entering r through it) to having crossed door j; ``from_inside[r][j]``: the mean
  over r's poses of the actions to cross door j — the planner's cost when it does not know where in r the
  robot stands. −1: not reachable inside r.

:meth:`RegionGraph.to_json` writes it as versioned JSON that a person can read (regions with kind,
outline, neighbours; doors with their regions, cells, centre, kind, target poses; the lengths).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from distnav.io import atomic_write
from distnav_runtime.graph import GRAPH_FORMAT, GRAPH_VERSION, Door, RegionGraph, RegionNode  # noqa: F401 (re-exported)

World = Any
"""A distnav.world.world.World (which imports this module, so it is not imported here)."""


def write_graph(graph: RegionGraph, path) -> None:
    """Write ``graph``'s JSON file (:meth:`RegionGraph.to_json`) atomically."""
    text = json.dumps(graph.to_json(), indent=1)
    atomic_write(Path(path), lambda tmp: tmp.write_text(text + "\n"))


# -------------------------------------------------------------------------------------------- building it
def _components(cells: np.ndarray, adjacent: list[tuple[int, int]]) -> list[np.ndarray]:
    """Connected components of ``cells`` under the undirected ``adjacent`` pairs (union-find)."""
    parent = {int(c): int(c) for c in cells}

    def root(c: int) -> int:
        while parent[c] != c:
            parent[c] = parent[parent[c]]
            c = parent[c]
        return c

    for a, b in adjacent:
        ra, rb = root(a), root(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    groups: dict[int, list[int]] = {}
    for c in sorted(parent):
        groups.setdefault(root(c), []).append(c)
    return [np.array(g, dtype=np.int64) for g in sorted(groups.values(), key=lambda g: g[0])]


def _layout_kinds(world: World) -> tuple[dict[str | None, str], dict[frozenset, list[str]]]:
    """What a procedural layout says: each space's kind (by name; None: a space without one), and the kinds of the
    doors of each pair of spaces."""
    layout = world.task.scene.layout or {}
    spaces = {s.get("name"): s.get("kind", "room") for s in layout.get("spaces", []) if isinstance(s, dict)}
    doors: dict[frozenset, list[str]] = {}
    for d in layout.get("doors", []):
        if isinstance(d, dict) and len(d.get("between", [])) == 2:
            doors.setdefault(frozenset(d["between"]), []).append(d.get("kind", "door"))
    return spaces, doors


def build_graph(world: World) -> RegionGraph:
    """The region graph of ``world`` (see the module docstring)."""
    grid = world.grid
    h = grid.num_headings
    labels = world.cell_region
    fwd = grid.forward_cell_neighbours()  # (C, H)
    src = np.repeat(np.arange(grid.num_cells), h)
    dst = fwd.ravel()
    ok = dst >= 0
    src, dst = src[ok], dst[ok]
    crossing = labels[src] != labels[dst]
    cross_src, cross_dst = src[crossing], dst[crossing]
    cross_heading = np.repeat(np.arange(h)[None], grid.num_cells, axis=0).ravel()[ok][crossing]
    same = ~crossing
    space_kinds, door_kinds = _layout_kinds(world)
    names = world.region_names
    positions = grid.positions

    doors: list[Door] = []
    num_regions = len(names)
    for a in range(num_regions):
        for b in range(a + 1, num_regions):
            pair = (labels[cross_src] == a) & (labels[cross_dst] == b)
            if not pair.any():
                continue
            boundary = np.unique(np.concatenate([cross_src[pair], cross_dst[pair]]))
            in_boundary = np.zeros(grid.num_cells, dtype=bool)
            in_boundary[boundary] = True
            links = [(int(u), int(v)) for u, v in zip(cross_src[pair], cross_dst[pair])]
            along = same & in_boundary[src] & in_boundary[dst]
            links += [(int(u), int(v)) for u, v in zip(src[along], dst[along])]
            for group in _components(boundary, links):
                cells = (group[labels[group] == a], group[labels[group] == b])
                cx, cy = positions[group].mean(axis=0)
                centre = (float(cx), float(cy))
                targets: list[tuple[float, float, float]] = []
                for side in (0, 1):
                    near, far = cells[side], cells[1 - side]
                    moves = np.isin(cross_src, near) & np.isin(cross_dst, far)
                    heading = int(np.bincount(cross_heading[moves], minlength=h).argmax())
                    middle = positions[far].mean(axis=0)
                    cell = far[np.argmin(np.linalg.norm(positions[far] - middle, axis=1))]
                    x, y = positions[cell]
                    targets.append((float(x), float(y), float(grid.heading_angle(heading))))
                doors.append(Door(len(doors), (a, b), cells, centre, "passage", (targets[0], targets[1])))
    # kinds from the layout, where the regions are its spaces: its doors of each pair, in the order found
    for pair, kinds in door_kinds.items():
        if not pair <= set(names):
            continue
        ids = {names.index(n) for n in pair}
        found = [d for d in doors if set(d.regions) == ids]
        for door, kind in zip(sorted(found, key=lambda d: d.centre), sorted(kinds)):
            door.kind = kind
        for door in found[len(kinds):]:
            door.kind = "passage"

    regions, lengths, inside = [], [], []
    for r, name in enumerate(names):
        mine = [d.id for d in doors if r in d.regions]
        cells_r = np.flatnonzero(labels == r)
        middle = positions[cells_r].mean(axis=0)
        centre_cell = cells_r[np.argmin(np.linalg.norm(positions[cells_r] - middle, axis=1))]
        cx, cy = positions[centre_cell]
        region_cfg = world.task.regions[r]
        regions.append(RegionNode(name, space_kinds.get(name, "region"), list(region_cfg.corners), int(len(cells_r)),
                                  mine, (float(cx), float(cy), 0.0)))
        allowed = np.repeat(labels == r, h)
        table = np.full((len(mine), len(mine)), -1, dtype=np.int64)
        means = np.full(len(mine), -1.0)
        region_poses = np.flatnonzero(allowed)
        for j, exit_id in enumerate(mine):
            dist = crossing_distances(world, doors[exit_id], r, allowed)
            reach = dist[region_poses]
            means[j] = float(reach[reach >= 0].mean()) if (reach >= 0).any() else -1.0
            for i, entry_id in enumerate(mine):
                entry = doors[entry_id].cells[doors[entry_id].side(r)]
                d = dist[(entry[:, None] * h + np.arange(h)[None]).ravel()]
                d = d[d >= 0]
                table[i, j] = int(d.min()) if len(d) else -1
        lengths.append(table)
        inside.append(means)
    return RegionGraph(world.task.name, regions, doors, lengths, inside, grid.step)


def crossing_distances(world: World, door: Door, region: int, allowed: np.ndarray | None = None) -> np.ndarray:
    """(N,) int32 actions from every pose to crossing ``door`` out of ``region``: reaching its far-side cells
    (any heading). ``allowed``: the poses a path may use (None: all)."""
    return world.grid.distances_to(world.door_targets(door, region, past_exit=True), allowed)
