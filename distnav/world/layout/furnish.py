"""Furniture placement: groups from a space's menu, out of clear zones, keeping passages connected."""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass

import numpy as np

from distnav.world.layout.furniture import MENUS
from distnav.world.layout.mesh import MeshBuilder
from distnav.world.layout.plan import SIDES, Rect, inner_floor, side_span
from distnav.world.layout.schema import LayoutConfig
from distnav.world.layout.style import Style


# --------------------------------------------------------------------------------------------
# Furniture placement
# --------------------------------------------------------------------------------------------
_COVERAGE = {"none": 0.0, "sparse": 0.12, "dense": 0.5}
"""Target fraction of a space's floor covered by furniture footprints (corridors: half of it)."""
_WALL_YAW = {"N": 0.0, "S": np.pi, "E": -np.pi / 2, "W": np.pi / 2}
"""Rotation that turns a group's back (+y) towards each side's wall."""


@dataclass
class _Placed:
    """A furniture group placed in a space."""

    rect: Rect
    """Its top-down footprint, metres."""
    side: str | None
    """The wall it stands against ("S", "N", "W", "E"), or None in the open."""
    top: float
    """Its height, metres."""


class _FreeSpace:
    """A coarse raster of where a 0.9 m-wide passage still exists in a space, to keep it connected.

    A cell is free when it is at least ``gap / 2`` (Chebyshev) from the walls and from every placed
    group, so free cells that touch mean a gap of at least ``gap`` between obstacles. Furniture is
    only accepted if the free cells stay one connected piece: crowded rooms may have dead ends
    behind furniture, but no part of the room that the agent could stand in is cut off.
    """

    RES = 0.1
    """Raster resolution, metres."""

    def __init__(self, inner: Rect, gap: float) -> None:
        self.inner, self.half = inner, gap / 2
        nx = max(1, int(round((inner.x1 - inner.x0) / self.RES)))
        ny = max(1, int(round((inner.y1 - inner.y0) / self.RES)))
        self.x = inner.x0 + (np.arange(nx) + 0.5) * (inner.x1 - inner.x0) / nx
        self.y = inner.y0 + (np.arange(ny) + 0.5) * (inner.y1 - inner.y0) / ny
        self.free = (
            (self.x[None, :] >= inner.x0 + self.half) & (self.x[None, :] <= inner.x1 - self.half)
            & (self.y[:, None] >= inner.y0 + self.half) & (self.y[:, None] <= inner.y1 - self.half)
        )
        self.pieces = self._count(self.free)

    @staticmethod
    def _count(free: np.ndarray) -> int:
        from scipy import ndimage

        labels, n = ndimage.label(free)
        if n <= 1:
            return n
        sizes = np.bincount(labels.ravel())[1:]
        return int(np.sum(sizes >= 3))  # slivers of one or two cells are rounding, not rooms

    def _without(self, rect: Rect) -> np.ndarray:
        r = rect.inset(-self.half)
        hit = (self.x[None, :] > r.x0) & (self.x[None, :] < r.x1) & (self.y[:, None] > r.y0) & (self.y[:, None] < r.y1)
        return self.free & ~hit

    def try_add(self, rect: Rect) -> bool:
        """Add ``rect`` if the free cells stay connected; return whether it was added."""
        free = self._without(rect)
        if self._count(free) > max(1, self.pieces):
            return False
        self.free = free
        return True


def furnish(b: MeshBuilder, layout: LayoutConfig, si: int, zones: list[Rect], st: Style,
             rng: np.random.Generator) -> dict[str, list[tuple[float, float, float]]]:
    """Place furniture groups in space ``si`` out of ``zones``; returns the wall spans they cover, by side.

    Groups are drawn from the space kind's menu until the coverage target is met or placement
    keeps failing. "wall" groups stand 2 cm from a wall, backs to it; "centre" groups anywhere at
    least 5 cm from walls. No two groups come closer than 2 cm, none enters a clear zone, and every
    group must leave the space's ``furniture_gap``-wide passages connected (:class:`_FreeSpace`).
    """
    space = layout.spaces[si]
    inner = inner_floor(space, layout.wall_thickness)
    target = _COVERAGE[space.furniture] * inner.area * (0.5 if space.kind == "corridor" else 1.0)
    if target <= 0:
        return {}
    menu = MENUS[space.kind]
    weights = np.array([w for _, w, _, _ in menu])
    counts = np.zeros(len(menu), dtype=int)
    sides = list(SIDES)
    if space.kind == "corridor":  # only along the long walls
        sides = ["S", "N"] if inner.x1 - inner.x0 >= inner.y1 - inner.y0 else ["W", "E"]
    free = _FreeSpace(inner, layout.furniture_gap)
    centre_area = inner.inset(0.05)
    placed: list[_Placed] = []
    covered, failures = 0.0, 0
    while covered < target and failures < 120:
        available = weights * (counts < np.array([m[3] for m in menu]))
        if not available.any():
            break
        pick = int(rng.choice(len(menu), p=available / available.sum()))
        factory, _, where, _ = menu[pick]
        group = factory(rng, st)
        found = None
        for _ in range(20):
            if where == "centre":
                yaw = float(rng.integers(4)) * np.pi / 2
                fp = group.footprint(yaw)
                if fp.x1 - fp.x0 > centre_area.x1 - centre_area.x0 or fp.y1 - fp.y0 > centre_area.y1 - centre_area.y0:
                    break
                dx = rng.uniform(centre_area.x0 - fp.x0, centre_area.x1 - fp.x1)
                dy = rng.uniform(centre_area.y0 - fp.y0, centre_area.y1 - fp.y1)
                side = None
            else:
                side = sides[int(rng.integers(len(sides)))]
                yaw = _WALL_YAW[side]
                fp = group.footprint(yaw)
                lo, hi = side_span(inner, side)
                size = fp.x1 - fp.x0 if side in ("S", "N") else fp.y1 - fp.y0
                if size > hi - lo - 0.04:
                    break
                u = rng.uniform(lo + 0.02, hi - 0.02 - size)
                if u - lo < 0.4:  # snap into the corner rather than leave a useless slot
                    u = lo + 0.02
                elif hi - (u + size) < 0.4:
                    u = hi - 0.02 - size
                if side == "N":
                    dx, dy = u - fp.x0, inner.y1 - 0.02 - fp.y1
                elif side == "S":
                    dx, dy = u - fp.x0, inner.y0 + 0.02 - fp.y0
                elif side == "W":
                    dx, dy = inner.x0 + 0.02 - fp.x0, u - fp.y0
                else:
                    dx, dy = inner.x1 - 0.02 - fp.x1, u - fp.y0
            rect = fp.shifted(dx, dy)
            if not rect.within(inner):
                continue
            if any(rect.too_close(z, 0.05) for z in zones) or any(rect.too_close(p.rect, 0.02) for p in placed):
                continue
            if not free.try_add(rect):
                continue
            found = (yaw, dx, dy, rect, side)
            break
        if found is None:
            failures += 1
            continue
        yaw, dx, dy, rect, side = found
        b.add(group, yaw=yaw, offset=(dx, dy, 0.0))
        counts[pick] += 1
        placed.append(_Placed(rect, side, group.top()))
        covered += rect.area
    spans: dict[str, list[tuple[float, float, float]]] = defaultdict(list)
    for p in placed:
        for side in SIDES:  # groups within 10 cm of a wall hide it: no posters behind them
            near = {"S": p.rect.y0 - inner.y0, "N": inner.y1 - p.rect.y1, "W": p.rect.x0 - inner.x0, "E": inner.x1 - p.rect.x1}[side]
            if near < 0.1:
                u0, u1 = (p.rect.x0, p.rect.x1) if side in ("S", "N") else (p.rect.y0, p.rect.y1)
                spans[side].append((u0, u1, p.top))
    return spans
