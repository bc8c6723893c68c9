"""Plan geometry: floor rectangles, the floor inside each space's walls, its sides, clear zones.

Clear zones (:func:`keep_clear_zones`) are the floor rectangles furniture keeps out of: in front
of every door, around every keep-free point, and Manhattan lanes linking them inside each space.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal, Sequence

from distnav.errors import ConfigError
from distnav.world.layout.schema import EPS, Door, LayoutConfig, SpaceConfig, resolve_doors

DOOR_ZONE_DEPTH = 1.2
"""How far in front of a door (on both sides) furniture is kept away, metres from the wall face."""
KEEP_FREE_HALF = 0.7
"""Half the side of the furniture-free square around each keep-free point, metres."""
WALL_CLEARANCE = 0.05
"""Clear zones stop this far from wall faces: baseboards, frames and posters stick out less."""


# --------------------------------------------------------------------------------------------
# Plan geometry: inner boxes, sides, clear zones
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Rect:
    """An axis-aligned rectangle in the floor plane, [x0, x1] × [y0, y1] metres."""

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def area(self) -> float:
        """Square metres (0 when empty)."""
        return max(0.0, self.x1 - self.x0) * max(0.0, self.y1 - self.y0)

    def inset(self, d: float) -> Rect:
        """The rectangle shrunk by ``d`` on every side (grown for negative ``d``)."""
        return Rect(self.x0 + d, self.y0 + d, self.x1 - d, self.y1 - d)

    def too_close(self, other: Rect, gap: float) -> bool:
        """True unless the two are at least ``gap`` apart along x or along y."""
        return (
            self.x0 < other.x1 + gap and other.x0 < self.x1 + gap and self.y0 < other.y1 + gap and other.y0 < self.y1 + gap
        )

    def contains(self, x: float, y: float) -> bool:
        """Whether (x, y) lies strictly inside."""
        return self.x0 < x < self.x1 and self.y0 < y < self.y1

    def within(self, outer: Rect) -> bool:
        """Whether this rectangle lies inside ``outer`` (edges may touch)."""
        return outer.x0 <= self.x0 and outer.y0 <= self.y0 and self.x1 <= outer.x1 and self.y1 <= outer.y1

    def clip(self, outer: Rect) -> Rect | None:
        """The part inside ``outer``, or None when they do not overlap."""
        r = Rect(max(self.x0, outer.x0), max(self.y0, outer.y0), min(self.x1, outer.x1), min(self.y1, outer.y1))
        return r if r.x0 < r.x1 and r.y0 < r.y1 else None

    def shifted(self, dx: float, dy: float) -> Rect:
        """The rectangle moved by (dx, dy) metres."""
        return Rect(self.x0 + dx, self.y0 + dy, self.x1 + dx, self.y1 + dy)


@dataclass(frozen=True)
class ClearZone:
    """A floor rectangle that furniture keeps out of (geometry between 0.05 and 2.5 m never enters it)."""

    space: str
    """The space it lies in."""
    kind: Literal["door", "lane", "keep"]
    """In front of a door, a lane between doors and keep-free points, or around a keep-free point."""
    rect: Rect
    """Its extent, metres."""




def inner_floor(space: SpaceConfig, t: float) -> Rect:
    """The floor inside a space's walls."""
    x0, y0, x1, y1 = space.box
    return Rect(x0 + t / 2, y0 + t / 2, x1 - t / 2, y1 - t / 2)


SIDES = ("S", "N", "W", "E")
"""Sides of a space: S at ymin, N at ymax, W at xmin, E at xmax."""


def door_side(door: Door, space: SpaceConfig) -> str:
    """Which side of ``space`` the door is in."""
    x0, y0, x1, y1 = space.box
    if door.orient == "h":
        return "S" if abs(door.c - y0) < EPS else "N"
    return "W" if abs(door.c - x0) < EPS else "E"


def side_span(inner: Rect, side: str) -> tuple[float, float]:
    """The along-wall extent of a side of the inner floor."""
    return (inner.x0, inner.x1) if side in ("S", "N") else (inner.y0, inner.y1)


def _segment_rect(p: tuple[float, float], q: tuple[float, float], half: float) -> Rect:
    return Rect(min(p[0], q[0]) - half, min(p[1], q[1]) - half, max(p[0], q[0]) + half, max(p[1], q[1]) + half)


def _lane_between(a: tuple, b: tuple) -> list[tuple[float, float]]:
    """Centre line of the Manhattan lane from ``a`` to ``b``; each is ("door", Door, side) or ("point", (x, y))."""
    if a[0] == "point" and b[0] == "door":
        a, b = b, a
    if a[0] == "point":  # point to point: an L
        (ax, ay), (bx, by) = a[1], b[1]
        return [(ax, ay), (bx, ay), (bx, by)]
    door, side = a[1], a[2]
    p = door.centre()
    if b[0] == "point":
        kx, ky = b[1]
        bend = (p[0], ky) if door.orient == "h" else (kx, p[1])
        return [p, bend, (kx, ky)]
    other = b[1]
    q = other.centre()
    if door.orient != other.orient:  # an L whose legs leave each door perpendicular to its wall
        bend = (p[0], q[1]) if door.orient == "h" else (q[0], p[1])
        return [p, bend, q]
    # Both doors in walls along the same axis: a Z, crossing halfway (or hugging a shared wall).
    inward = {"S": 1.0, "N": -1.0, "W": 1.0, "E": -1.0}[side]
    if abs(door.c - other.c) < EPS:
        mid = door.c + inward * 1.0
    else:
        mid = 0.5 * (door.c + other.c)
    if door.orient == "h":
        return [p, (p[0], mid), (q[0], mid), q]
    return [p, (mid, p[1]), (mid, q[1]), q]


def keep_clear_zones(layout: LayoutConfig, keep_free: Sequence[Sequence[float]] = ()) -> list[ClearZone]:
    """The floor rectangles furniture keeps out of: door zones, lanes and keep-free squares.

    ``keep_free`` are (x, y) points in metres (the task's start and goal); each must lie on the
    floor of some space. Zones stop :data:`WALL_CLEARANCE` short of wall faces.
    """
    doors = resolve_doors(layout, layout.source)
    t = layout.wall_thickness
    half = layout.lane_width / 2
    points = [(float(p[0]), float(p[1])) for p in keep_free]
    owner = []
    for x, y in points:
        inside = [i for i, s in enumerate(layout.spaces) if inner_floor(s, t).contains(x, y)]
        if not inside:
            raise ConfigError(
                f"{layout.source}: the keep-free point ({x:g}, {y:g}) (the task's start or goal) is not on the floor "
                f"of any space; move it inside a space box, at least 0.6 m from its walls"
            )
        owner.append(inside[0])

    zones: list[ClearZone] = []
    for si, space in enumerate(layout.spaces):
        usable = inner_floor(space, t).inset(WALL_CLEARANCE)
        ends: list[tuple] = []
        for door in doors:
            if si not in door.spaces:
                continue
            side = door_side(door, space)
            ends.append(("door", door, side))
            reach = max(door.hi - door.lo + 0.4, layout.lane_width) / 2
            depth = t / 2 + DOOR_ZONE_DEPTH
            inward = {"S": 1.0, "N": -1.0, "W": 1.0, "E": -1.0}[side]
            c_far = door.c + inward * depth
            if door.orient == "h":
                rect = Rect(door.at - reach, min(door.c, c_far), door.at + reach, max(door.c, c_far))
            else:
                rect = Rect(min(door.c, c_far), door.at - reach, max(door.c, c_far), door.at + reach)
            clipped = rect.clip(usable)
            if clipped is not None:
                zones.append(ClearZone(space.name, "door", clipped))
        for p, o in zip(points, owner):
            if o == si:
                ends.append(("point", p))
                clipped = Rect(p[0] - KEEP_FREE_HALF, p[1] - KEEP_FREE_HALF, p[0] + KEEP_FREE_HALF, p[1] + KEEP_FREE_HALF).clip(usable)
                if clipped is not None:
                    zones.append(ClearZone(space.name, "keep", clipped))
        for i in range(len(ends)):
            for j in range(i + 1, len(ends)):
                line = _lane_between(ends[i], ends[j])
                for p, q in zip(line, line[1:]):
                    clipped = _segment_rect(p, q, half).clip(usable)
                    if clipped is not None:
                        zones.append(ClearZone(space.name, "lane", clipped))
    return zones
