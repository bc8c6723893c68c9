"""The building's structure: floor slabs with their patterns, walls with door openings and lintels."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from distnav.world.layout.mesh import MeshBuilder, rgb
from distnav.world.layout.plan import Rect
from distnav.world.layout.schema import EPS, Door, LayoutConfig, SpaceConfig
from distnav.world.layout.style import Style

_EXTERIOR = rgb((168, 164, 156))
_WALL_TOP = rgb((205, 205, 200))


# --------------------------------------------------------------------------------------------
# Floors, walls, doors
# --------------------------------------------------------------------------------------------
def build_floor(b: MeshBuilder, space: SpaceConfig, st: Style, thickness: float, rng: np.random.Generator) -> None:
    """The space's slab (top at z = 0) with its top split into pattern quads."""
    x0, y0, x1, y1 = space.box
    b.box((x0, y0, -thickness), (x1, y1, 0.0), st.floor * 0.8, skip=("+z", "-z"))

    def top(ax: float, ay: float, bx: float, by: float, colour: np.ndarray) -> None:
        b.quad((ax, ay, 0.0), (bx, ay, 0.0), (bx, by, 0.0), (ax, by, 0.0), colour)

    s = st.tile
    xs = np.append(np.arange(x0, x1 - 1e-6, s), x1)
    ys = np.append(np.arange(y0, y1 - 1e-6, s), y1)
    if st.pattern in ("plain", "checker"):
        for i in range(len(xs) - 1):
            for j in range(len(ys) - 1):
                alt = st.pattern == "checker" and (i + j) % 2 == 1
                top(xs[i], ys[j], xs[i + 1], ys[j + 1], st.floor_alt if alt else st.floor)
    elif st.pattern == "stripes":
        for j in range(len(ys) - 1):
            for i in range(len(xs) - 1):  # stripes along x, split into tiles so faces stay small
                top(xs[i], ys[j], xs[i + 1], ys[j + 1], st.floor_alt if j % 2 else st.floor)
    else:  # planks: rows along x, staggered seams, each plank its own mix of the two colours
        for j in range(len(ys) - 1):
            x = x0 - rng.uniform(0.0, 1.0)
            while x < x1:
                end = x + rng.uniform(0.8, 1.6)
                mix = rng.uniform(0.0, 1.0)
                if end > x0 + 0.01:
                    top(max(x, x0), ys[j], min(end, x1), ys[j + 1], st.floor * (1 - mix) + st.floor_alt * mix)
                x = end


def build_walls(b: MeshBuilder, layout: LayoutConfig, doors: list[Door], styles: list[Style]) -> None:
    """Wall boxes along every box edge, minus door openings, with lintels and jambs.

    Each edge line is split at every box corner and door edge, so both faces of a wall piece
    border one space each and take its wall colour. Where walls meet, walls along x own the
    corner square and walls along y stop at their faces, so no two wall boxes overlap.
    """
    t, top_z, bottom_z = layout.wall_thickness, layout.wall_height, -layout.floor_thickness
    key = lambda v: round(float(v), 6)  # noqa: E731
    lines: dict[tuple[str, float], list[tuple[float, float]]] = defaultdict(list)
    for space in layout.spaces:
        x0, y0, x1, y1 = space.box
        lines[("h", key(y0))].append((x0, x1))
        lines[("h", key(y1))].append((x0, x1))
        lines[("v", key(x0))].append((y0, y1))
        lines[("v", key(x1))].append((y0, y1))
    openings: dict[tuple[str, float], list[Door]] = defaultdict(list)
    for door in doors:
        openings[(door.orient, key(door.c))].append(door)

    def is_wall(line: tuple[str, float], s: float) -> bool:
        if line not in lines or not any(lo < s < hi for lo, hi in lines[line]):
            return False
        return not any(d.lo < s < d.hi for d in openings.get(line, []))

    def colour_at(x: float, y: float) -> np.ndarray:
        for i, space in enumerate(layout.spaces):
            if Rect(*space.box).contains(x, y):
                return styles[i].wall
        return _EXTERIOR

    for line, intervals in lines.items():
        orient, c = line
        edges = {p for iv in intervals for p in iv} | {p for d in openings.get(line, []) for p in (d.lo, d.hi)}
        pts = sorted(edges)
        for p, q in zip(pts, pts[1:]):
            if q - p < EPS or not is_wall(line, 0.5 * (p + q)):
                continue
            ends = [p, q]
            caps: dict[int, np.ndarray | None] = {}  # None: the wall's own colour there
            for k, (e, outward) in enumerate(((p, -1.0), (q, 1.0))):
                perp = ("v" if orient == "h" else "h", key(e))
                crossing = is_wall(perp, c - 1e-4) or is_wall(perp, c + 1e-4)
                continues = is_wall(line, e + outward * 1e-4)
                jamb = next((d for d in openings.get(line, []) if abs(e - d.lo) < EPS or abs(e - d.hi) < EPS), None)
                if orient == "v":
                    if crossing:
                        ends[k] = e - outward * t / 2  # stop at the face of the wall along x
                    elif not continues:
                        caps[k] = styles[jamb.spaces[0]].trim if jamb else None
                elif not continues:
                    if jamb is None and crossing:
                        ends[k] = e + outward * t / 2  # own the corner square
                    caps[k] = styles[jamb.spaces[0]].trim if jamb else None
            s0, s1 = ends
            mid = 0.5 * (s0 + s1)
            if orient == "h":
                lo, hi = (s0, c - t / 2, bottom_z), (s1, c + t / 2, top_z)
                faces = {"+y": colour_at(mid, c + t / 2 + 0.01), "-y": colour_at(mid, c - t / 2 - 0.01), "+z": _WALL_TOP}
                cap_names = ("-x", "+x")
                cap_probe = [(s0 - 0.01, c), (s1 + 0.01, c)]
            else:
                lo, hi = (c - t / 2, s0, bottom_z), (c + t / 2, s1, top_z)
                faces = {"+x": colour_at(c + t / 2 + 0.01, mid), "-x": colour_at(c - t / 2 - 0.01, mid), "+z": _WALL_TOP}
                cap_names = ("-y", "+y")
                cap_probe = [(c, s0 - 0.01), (c, s1 + 0.01)]
            skip = ["-z"]
            for k in (0, 1):
                if k not in caps:
                    skip.append(cap_names[k])
                else:
                    cap = caps[k]
                    faces[cap_names[k]] = cap if cap is not None else colour_at(*cap_probe[k])
            b.box(lo, hi, _EXTERIOR, skip=skip, faces=faces)

    for door in doors:
        if door.kind == "opening":  # open to the wall's full height: no lintel, no threshold
            continue
        a, c = door.spaces[0], door.c
        if door.orient == "h":
            lo, hi = (door.lo, c - t / 2, layout.door_height), (door.hi, c + t / 2, top_z)
            faces = {"+y": colour_at(door.at, c + t), "-y": colour_at(door.at, c - t), "-z": styles[a].trim * 0.9}
            b.box(lo, hi, _WALL_TOP, skip=("-x", "+x"), faces=faces)
            b.quad((door.lo, c - t / 2, 0.003), (door.hi, c - t / 2, 0.003), (door.hi, c + t / 2, 0.003),
                   (door.lo, c + t / 2, 0.003), styles[a].trim)
        else:
            lo, hi = (c - t / 2, door.lo, layout.door_height), (c + t / 2, door.hi, top_z)
            faces = {"+x": colour_at(c + t, door.at), "-x": colour_at(c - t, door.at), "-z": styles[a].trim * 0.9}
            b.box(lo, hi, _WALL_TOP, skip=("-y", "+y"), faces=faces)
            b.quad((c - t / 2, door.lo, 0.003), (c + t / 2, door.lo, 0.003), (c + t / 2, door.hi, 0.003),
                   (c - t / 2, door.hi, 0.003), styles[a].trim)
