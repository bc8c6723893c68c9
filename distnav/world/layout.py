"""Procedural indoor scenes: rooms, corridors and halls joined by doors, furnished and decorated.

A task YAML describes a building under ``scene: {layout: ...}``; :func:`parse_layout` reads it
into a :class:`LayoutConfig` (strictly: unknown keys and inconsistent geometry are
:class:`~distnav.errors.ConfigError`\\ s naming the key path) and :func:`build_layout` turns it into
one coloured :class:`trimesh.Trimesh`::

    scene:
      layout:
        seed: 7                     # furniture, decor and colour jitter all follow from it
        wall_height: 3.0
        wall_thickness: 0.1
        door_height: 2.1
        spaces:
          - {name: office, kind: room, box: [0, 0, 6, 6], palette: office_sand, furniture: dense}
          - {name: corridor, kind: corridor, box: [0, 6, 14, 8], furniture: sparse, decor: many}
        doors:
          - {between: [office, corridor], at: 4.6, width: 1.0}   # at: x of the door's centre
        palettes:                   # optional: new palettes (or replacements of built-in ones)
          - {name: my_blue, wall: [210, 220, 235], floor: [70, 80, 110], floor_pattern: stripes}

Conventions: metres, z up, the floor's top at z = 0. Each space is an axis-aligned box; boxes of
adjacent spaces touch exactly (share an edge segment) and never overlap. Walls are centred on the
box edges (half of a wall's thickness lies inside each space), so a space's usable floor is its
box shrunk by half a wall thickness on every side. A door is an opening cut in the wall two
spaces share, from the floor to ``door_height``, with a lintel above it.

Furniture keeps clear of *clear zones* (:func:`keep_clear_zones`): a zone in front of every door
on both sides, a square around every keep-free point (the task's start and goal), and lanes
``lane_width`` wide that link, inside each space, every keep-free point with every door and every
pair of doors. Lanes are Manhattan paths (an L or a Z whose legs leave each door perpendicular to
its wall), so a 4-connected lattice route always fits in them. Furniture groups also stay
``furniture_gap`` apart from one another and from walls they do not stand against, so the rest of
a room stays traversable around them.

The renderer draws unlit flat colours, so simple shading (a fixed light direction) and a little
per-face colour jitter are baked into the vertex colours. Faces share no vertices: every face is
flat-coloured.
"""

from __future__ import annotations

import functools
import math
from collections import defaultdict
from dataclasses import dataclass, field
from typing import Callable, Literal, Sequence

import numpy as np
import trimesh

from distnav.config import from_dict
from distnav.errors import ConfigError

Colour = tuple[int, int, int]
"""An RGB colour, each component an integer 0–255."""

MIN_DOOR_WIDTH = 0.9
"""Narrowest door opening accepted, metres (a 0.2 m-radius agent needs 0.4 m plus clearance)."""
DOOR_ZONE_DEPTH = 1.2
"""How far in front of a door (on both sides) furniture is kept away, metres from the wall face."""
KEEP_FREE_HALF = 0.7
"""Half the side of the furniture-free square around each keep-free point, metres."""
WALL_CLEARANCE = 0.05
"""Clear zones stop this far from wall faces: baseboards, frames and posters stick out less."""
DECOR_DEPTH = 0.03
"""The most that wall decor (posters, boards, frames, baseboards) sticks out of a wall, metres."""
LIGHT_DIRECTION = np.array([0.35, 0.55, 0.76]) / np.linalg.norm([0.35, 0.55, 0.76])
"""Fixed direction of the baked light (unit vector, world frame)."""

_EPS = 1e-6


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------
def _at(where: str, key: str) -> str:
    """``where`` + ``key`` joined the way :func:`distnav.config.from_dict` joins key paths."""
    sep = "." if where and not where.endswith(": ") else ""
    return f"{where}{sep}{key}"


@dataclass
class PaletteConfig:
    """A named colour scheme for spaces: walls, floor and its pattern, trim and furniture colours.

    Colours are RGB lists of integers 0–255. Several spaces may share a palette; each space still
    gets its own small variation of it and its own furniture and decor.
    """

    name: str
    """Name that spaces refer to in their ``palette`` key."""
    wall: Colour
    """Wall paint."""
    floor: Colour
    """Main floor colour."""
    floor_alt: Colour | None = None
    """Second colour of the floor pattern; defaults to ``floor`` 15 % darker."""
    floor_pattern: Literal["plain", "checker", "stripes", "planks"] = "checker"
    """How the floor is split into coloured quads: even tiles, a checkerboard, stripes along x, wooden planks."""
    tile: float = 0.5
    """Tile size, stripe width or plank width, metres."""
    trim: Colour = (80, 80, 80)
    """Baseboards, door frames and door thresholds."""
    accent: Colour = (40, 90, 170)
    """Upholstery, signs and poster highlights."""
    wood: Colour = (170, 130, 90)
    """Table tops, desks and shelves."""
    metal: Colour = (70, 70, 75)
    """Legs, chair bases and metal cabinets."""

    def validate(self, where: str) -> None:
        for name in ("wall", "floor", "floor_alt", "trim", "accent", "wood", "metal"):
            value = getattr(self, name)
            if value is not None and not all(0 <= v <= 255 for v in value):
                raise ConfigError(f"{_at(where, name)}: colour components must be integers 0-255, got {list(value)}")
        if not 0.05 <= self.tile <= 5.0:
            raise ConfigError(f"{_at(where, 'tile')}: must be between 0.05 and 5 m, got {self.tile}")


BUILTIN_PALETTES: dict[str, PaletteConfig] = {
    p.name: p
    for p in (
        PaletteConfig("office_blue", wall=(212, 220, 228), floor=(78, 92, 122), floor_alt=(66, 78, 104),
                      floor_pattern="stripes", tile=0.5, trim=(62, 68, 80), accent=(38, 86, 168),
                      wood=(186, 156, 116), metal=(68, 70, 76)),
        PaletteConfig("office_sand", wall=(228, 214, 186), floor=(152, 106, 64), floor_alt=(126, 86, 52),
                      floor_pattern="planks", tile=0.2, trim=(108, 78, 52), accent=(196, 96, 40),
                      wood=(206, 196, 172), metal=(92, 92, 92)),
        PaletteConfig("office_green", wall=(204, 220, 198), floor=(146, 148, 136), floor_alt=(116, 122, 110),
                      floor_pattern="checker", tile=0.5, trim=(58, 80, 60), accent=(58, 128, 70),
                      wood=(150, 110, 78), metal=(50, 52, 54)),
        PaletteConfig("lab_white", wall=(236, 236, 232), floor=(220, 220, 214), floor_alt=(168, 174, 180),
                      floor_pattern="checker", tile=0.4, trim=(120, 126, 132), accent=(0, 138, 150),
                      wood=(228, 228, 222), metal=(150, 156, 162)),
        PaletteConfig("corridor_grey", wall=(204, 198, 188), floor=(162, 152, 136), floor_alt=(110, 104, 94),
                      floor_pattern="checker", tile=0.6, trim=(60, 60, 60), accent=(164, 40, 40),
                      wood=(140, 100, 70), metal=(82, 82, 84)),
        PaletteConfig("corridor_teal", wall=(182, 206, 204), floor=(96, 104, 110), floor_alt=(124, 134, 138),
                      floor_pattern="stripes", tile=0.3, trim=(40, 70, 72), accent=(230, 150, 30),
                      wood=(160, 120, 84), metal=(60, 64, 66)),
        PaletteConfig("hall_stone", wall=(232, 224, 204), floor=(206, 196, 176), floor_alt=(150, 140, 124),
                      floor_pattern="checker", tile=1.0, trim=(92, 70, 50), accent=(150, 32, 52),
                      wood=(120, 80, 50), metal=(40, 40, 42)),
        PaletteConfig("hall_slate", wall=(192, 198, 210), floor=(96, 102, 112), floor_alt=(142, 148, 158),
                      floor_pattern="checker", tile=0.8, trim=(40, 42, 52), accent=(222, 164, 30),
                      wood=(172, 132, 92), metal=(58, 60, 62)),
    )
}
"""The palettes a layout can name without defining them."""

DEFAULT_PALETTE = {"room": "office_blue", "corridor": "corridor_grey", "hall": "hall_stone"}
"""Palette of a space that names none, by kind."""


@dataclass
class SpaceConfig:
    """One room, corridor or hall: an axis-aligned box of floor surrounded by walls."""

    name: str
    """Unique name (doors refer to it; regions usually share it)."""
    box: tuple[float, float, float, float]
    """[xmin, ymin, xmax, ymax] in metres, the centre lines of its walls."""
    kind: Literal["room", "corridor", "hall"] = "room"
    """What furniture and decor it gets: offices, benches and plants along walls, or lounges."""
    palette: str | None = None
    """Name of a built-in or layout palette; defaults by kind (office_blue, corridor_grey, hall_stone)."""
    furniture: Literal["none", "sparse", "dense"] = "sparse"
    """How much furniture: none, a few groups (~10 % of the floor), or crowded (~30 %)."""
    decor: Literal["none", "some", "many"] = "some"
    """How many posters, boards, pictures and windows on its walls."""

    def validate(self, where: str) -> None:
        if not self.name.replace("_", "").replace("-", "").isalnum():
            raise ConfigError(f"{_at(where, 'name')}: '{self.name}' is not a usable name (letters, digits, '_' and '-')")
        x0, y0, x1, y1 = self.box
        if not (x0 < x1 and y0 < y1):
            raise ConfigError(f"{_at(where, 'box')}: expected [xmin, ymin, xmax, ymax] with min < max, got {list(self.box)}")
        if min(x1 - x0, y1 - y0) < 1.0:
            raise ConfigError(
                f"{_at(where, 'box')}: {x1 - x0:g} × {y1 - y0:g} m is too small for a space (at least 1 m each way)"
            )

    @property
    def palette_name(self) -> str:
        """The palette used: the one named, or the default of its kind."""
        return self.palette or DEFAULT_PALETTE[self.kind]

    @property
    def area(self) -> float:
        """Floor area of the box, square metres."""
        x0, y0, x1, y1 = self.box
        return (x1 - x0) * (y1 - y0)


@dataclass
class DoorConfig:
    """An opening in the wall two spaces share."""

    between: tuple[str, str]
    """Names of the two spaces; their boxes must share an edge segment."""
    at: float
    """Coordinate of the door's centre along the shared wall: x for a wall along x, y for a wall along y."""
    width: float = 1.0
    """Width of the opening, metres (at least 0.9)."""

    def validate(self, where: str) -> None:
        if self.width < MIN_DOOR_WIDTH:
            raise ConfigError(
                f"{_at(where, 'width')}: {self.width:g} is narrower than {MIN_DOOR_WIDTH} m "
                f"(the 0.4 m-wide agent needs clearance; use a width of at least {MIN_DOOR_WIDTH})"
            )
        if self.between[0] == self.between[1]:
            raise ConfigError(f"{_at(where, 'between')}: a door must join two different spaces, got {list(self.between)}")


@dataclass
class LayoutConfig:
    """A procedural building: spaces, the doors between them, and how they are built and furnished."""

    spaces: list[SpaceConfig]
    """The rooms, corridors and halls."""
    doors: list[DoorConfig] = field(default_factory=list)
    """Openings between spaces."""
    seed: int = 0
    """Seed of furniture placement, decor and colour jitter (numpy default_rng)."""
    wall_height: float = 3.0
    """Height of the walls, metres (there is no ceiling)."""
    wall_thickness: float = 0.1
    """Thickness of every wall, metres, centred on the box edges."""
    door_height: float = 2.1
    """Height of door openings, metres; a lintel fills the wall above."""
    floor_thickness: float = 0.05
    """Thickness of the floor slabs below z = 0, metres."""
    lane_width: float = 1.2
    """Width of the furniture-free lanes between keep-free points and doors, metres."""
    furniture_gap: float = 0.9
    """Least free gap between furniture groups (and between a group and walls it does not stand against), metres."""
    palettes: list[PaletteConfig] = field(default_factory=list)
    """Extra named palettes (a name of a built-in palette replaces it)."""
    source: str = field(default="scene.layout", init=False, compare=False, repr=False)
    """Where the layout was read from, for error messages (set by :func:`parse_layout`)."""

    def validate(self, where: str) -> None:
        def fail(key: str, message: str) -> None:
            raise ConfigError(f"{_at(where, key)}: {message}")

        if not self.spaces:
            fail("spaces", "at least one space is needed")
        if not 0.02 <= self.wall_thickness <= 0.5:
            fail("wall_thickness", f"must be between 0.02 and 0.5 m, got {self.wall_thickness}")
        if not 1.8 <= self.door_height:
            fail("door_height", f"must be at least 1.8 m so the agent passes under the lintel, got {self.door_height}")
        if not self.door_height + 0.1 <= self.wall_height <= 20.0:
            fail(
                "wall_height",
                f"{self.wall_height} must be above door_height ({self.door_height}) by at least 0.1 m (room for the "
                "lintel and door frame) and at most 20 m",
            )
        if not 0 < self.floor_thickness <= 0.5:
            fail("floor_thickness", f"must be between 0 and 0.5 m, got {self.floor_thickness}")
        if not 0.9 <= self.lane_width <= 5.0:
            fail("lane_width", f"must be between 0.9 and 5 m, got {self.lane_width}")
        if not 0.5 <= self.furniture_gap <= 5.0:
            fail("furniture_gap", f"must be between 0.5 and 5 m, got {self.furniture_gap}")

        palette_names = [p.name for p in self.palettes]
        for i, name in enumerate(palette_names):
            if palette_names.index(name) != i:
                fail(f"palettes[{i}].name", f"the palette name '{name}' is used twice")
        known_palettes = sorted(set(BUILTIN_PALETTES) | set(palette_names))

        names = [s.name for s in self.spaces]
        for j, space in enumerate(self.spaces):
            if names.index(space.name) != j:
                fail(f"spaces[{j}].name", f"the space name '{space.name}' is used twice")
            if space.palette_name not in known_palettes:
                fail(f"spaces[{j}].palette", f"unknown palette '{space.palette_name}'{_did_you_mean(space.palette_name, known_palettes)}")
            for i in range(j):
                other = self.spaces[i]
                ox, oy = _overlap_1d(space.box[0::2], other.box[0::2]), _overlap_1d(space.box[1::2], other.box[1::2])
                if ox > _EPS and oy > _EPS:
                    fail(
                        f"spaces[{j}].box",
                        f"space '{space.name}' {list(space.box)} overlaps space '{other.name}' (spaces[{i}]) by "
                        f"{ox:.2f} × {oy:.2f} m; adjacent spaces must only touch along an edge",
                    )
                gap_x, gap_y = -ox, -oy
                for gap, along in ((gap_x, oy), (gap_y, ox)):
                    if _EPS < gap < 2 * self.wall_thickness and along > _EPS:
                        fail(
                            f"spaces[{j}].box",
                            f"space '{space.name}' is only {gap:.3f} m from space '{other.name}' (spaces[{i}]): their "
                            f"walls would collide; make the edges coincide (a shared wall) or leave at least "
                            f"{2 * self.wall_thickness:g} m",
                        )

        for k, door in enumerate(self.doors):
            for n, name in enumerate(door.between):
                if name not in names:
                    fail(f"doors[{k}].between[{n}]", f"unknown space '{name}'{_did_you_mean(name, names)}")
        doors = _resolve_doors(self, where)
        for k, door in enumerate(doors):
            for m in range(k):
                other = doors[m]
                if other.orient == door.orient and abs(other.c - door.c) < _EPS:
                    if door.lo < other.hi + self.wall_thickness and other.lo < door.hi + self.wall_thickness:
                        fail(
                            f"doors[{k}].at",
                            f"the door overlaps doors[{m}] in the same wall (openings {door.lo:g}–{door.hi:g} and "
                            f"{other.lo:g}–{other.hi:g}); move one or make them narrower",
                        )

    @property
    def floor_area(self) -> float:
        """Total floor area of all spaces' boxes, square metres."""
        return float(sum(s.area for s in self.spaces))

    def palette(self, name: str) -> PaletteConfig:
        """The palette called ``name``: the layout's own, else the built-in one."""
        for p in self.palettes:
            if p.name == name:
                return p
        return BUILTIN_PALETTES[name]

    def space_index(self, name: str) -> int:
        """Position of the space called ``name`` in ``spaces``."""
        return [s.name for s in self.spaces].index(name)


def _did_you_mean(name: str, choices: Sequence[str]) -> str:
    import difflib

    close = difflib.get_close_matches(name, list(choices), n=1)
    return f" (did you mean '{close[0]}'?)" if close else f" (known: {', '.join(choices)})"


def _overlap_1d(a: Sequence[float], b: Sequence[float]) -> float:
    """Length of the overlap of intervals ``a`` and ``b`` (negative: the gap between them)."""
    return min(a[1], b[1]) - max(a[0], b[0])


def parse_layout(data: dict, where: str) -> LayoutConfig:
    """Read and validate a ``scene.layout`` mapping; ``where`` prefixes error messages ("FILE: scene.layout")."""
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: expected a mapping with 'spaces' (and 'doors', 'seed', ...), got {data!r}")
    layout = from_dict(LayoutConfig, data, where)
    layout.source = where
    return layout


# --------------------------------------------------------------------------------------------
# Plan geometry: doors, inner boxes, clear zones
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


@dataclass(frozen=True)
class _Door:
    """A door resolved to plan geometry."""

    index: int
    spaces: tuple[int, int]
    orient: str
    """"h": the wall runs along x at y = c; "v": it runs along y at x = c."""
    c: float
    lo: float
    hi: float
    """The opening spans [lo, hi] along the wall."""

    @property
    def at(self) -> float:
        return 0.5 * (self.lo + self.hi)

    def centre(self) -> tuple[float, float]:
        return (self.at, self.c) if self.orient == "h" else (self.c, self.at)


def _resolve_doors(layout: LayoutConfig, where: str) -> list[_Door]:
    """Each door's wall line and opening, checked against its two spaces' shared wall."""
    names = [s.name for s in layout.spaces]
    t = layout.wall_thickness
    doors = []
    for k, door in enumerate(layout.doors):
        ia, ib = names.index(door.between[0]), names.index(door.between[1])
        a, b = layout.spaces[ia].box, layout.spaces[ib].box
        shared = None
        for orient, axis in (("v", 0), ("h", 1)):  # "v": a wall along y at x = c (boxes side by side in x)
            along = 1 - axis
            for c in {a[axis + 2], a[axis]}:
                touching = (abs(a[axis + 2] - b[axis]) < _EPS and abs(c - a[axis + 2]) < _EPS) or (
                    abs(a[axis] - b[axis + 2]) < _EPS and abs(c - a[axis]) < _EPS
                )
                lo, hi = max(a[along], b[along]), min(a[along + 2], b[along + 2])
                if touching and hi - lo > _EPS:
                    shared = (orient, c, lo, hi)
        if shared is None:
            raise ConfigError(
                f"{_at(where, f'doors[{k}].between')}: spaces '{door.between[0]}' {list(a)} and '{door.between[1]}' "
                f"{list(b)} do not share a wall; a door needs two boxes that touch along an edge"
            )
        orient, c, seg_lo, seg_hi = shared
        axis_name = "x" if orient == "h" else "y"
        lo, hi = door.at - door.width / 2, door.at + door.width / 2
        if lo < seg_lo + t - _EPS or hi > seg_hi - t + _EPS:
            if seg_hi - seg_lo - 2 * t < door.width:
                hint = f"the shared wall is only {seg_hi - seg_lo:g} m long: too short for a {door.width:g} m door"
            else:
                hint = (
                    f"keep it {t:g} m from the ends: at must be between {seg_lo + t + door.width / 2:g} "
                    f"and {seg_hi - t - door.width / 2:g}"
                )
            raise ConfigError(
                f"{_at(where, f'doors[{k}].at')}: a {door.width:g} m door centred at {axis_name} = {door.at:g} does not "
                f"fit the wall '{door.between[0]}' and '{door.between[1]}' share ({axis_name} from {seg_lo:g} to "
                f"{seg_hi:g}); {hint}"
            )
        doors.append(_Door(k, (ia, ib), orient, float(c), float(lo), float(hi)))
    return doors


def _inner(space: SpaceConfig, t: float) -> Rect:
    """The floor inside a space's walls."""
    x0, y0, x1, y1 = space.box
    return Rect(x0 + t / 2, y0 + t / 2, x1 - t / 2, y1 - t / 2)


_SIDES = ("S", "N", "W", "E")
"""Sides of a space: S at ymin, N at ymax, W at xmin, E at xmax."""


def _door_side(door: _Door, space: SpaceConfig) -> str:
    """Which side of ``space`` the door is in."""
    x0, y0, x1, y1 = space.box
    if door.orient == "h":
        return "S" if abs(door.c - y0) < _EPS else "N"
    return "W" if abs(door.c - x0) < _EPS else "E"


def _segment_rect(p: tuple[float, float], q: tuple[float, float], half: float) -> Rect:
    return Rect(min(p[0], q[0]) - half, min(p[1], q[1]) - half, max(p[0], q[0]) + half, max(p[1], q[1]) + half)


def _lane_between(a: tuple, b: tuple) -> list[tuple[float, float]]:
    """Centre line of the Manhattan lane from ``a`` to ``b``; each is ("door", _Door, side) or ("point", (x, y))."""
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
    if abs(door.c - other.c) < _EPS:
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
    doors = _resolve_doors(layout, layout.source)
    t = layout.wall_thickness
    half = layout.lane_width / 2
    points = [(float(p[0]), float(p[1])) for p in keep_free]
    owner = []
    for x, y in points:
        inside = [i for i, s in enumerate(layout.spaces) if _inner(s, t).contains(x, y)]
        if not inside:
            raise ConfigError(
                f"{layout.source}: the keep-free point ({x:g}, {y:g}) (the task's start or goal) is not on the floor "
                f"of any space; move it inside a space box, at least 0.6 m from its walls"
            )
        owner.append(inside[0])

    zones: list[ClearZone] = []
    for si, space in enumerate(layout.spaces):
        usable = _inner(space, t).inset(WALL_CLEARANCE)
        ends: list[tuple] = []
        for door in doors:
            if si not in door.spaces:
                continue
            side = _door_side(door, space)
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


# --------------------------------------------------------------------------------------------
# Mesh building
# --------------------------------------------------------------------------------------------
_BOX_FACES = {
    # corner index = ix + 2 * iy + 4 * iz; quads wound counterclockwise seen from outside
    "-z": (0, 2, 3, 1),
    "+z": (4, 5, 7, 6),
    "+x": (1, 3, 7, 5),
    "-x": (0, 4, 6, 2),
    "+y": (2, 6, 7, 3),
    "-y": (0, 1, 5, 4),
}


_CORNER_BITS = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], dtype=bool)


@functools.lru_cache(maxsize=None)
def _box_faces(skip: tuple[str, ...]) -> tuple[list[str], np.ndarray]:
    """The faces a box keeps and the corner index of each of their triangles' vertices."""
    names = [n for n in _BOX_FACES if n not in skip]
    idx = np.array([[_BOX_FACES[n][k] for k in (0, 1, 2, 0, 2, 3)] for n in names]).reshape(-1)
    return names, idx


def _rgb(colour: Sequence[float]) -> np.ndarray:
    """An RGB colour 0–255 as floats 0–1."""
    return np.asarray(colour, dtype=np.float64)[:3] / 255.0


class _MeshBuilder:
    """Accumulates flat-coloured triangles (no shared vertices) with a jitter group per face."""

    def __init__(self) -> None:
        self._tris: list[np.ndarray] = []
        self._cols: list[np.ndarray] = []
        self._groups: list[np.ndarray] = []
        self.num_groups = 0
        self._footprints: dict[tuple[float, float], Rect] = {}

    def _append(self, tris: np.ndarray, colour: np.ndarray, groups: np.ndarray) -> None:
        self._tris.append(np.asarray(tris, dtype=np.float64).reshape(-1, 3, 3))
        self._cols.append(np.broadcast_to(np.asarray(colour, dtype=np.float64), (len(groups), 3)))
        self._groups.append(groups + self.num_groups)
        self.num_groups += int(groups[-1]) + 1 if len(groups) else 0  # group ids ascend
        self._footprints.clear()

    def quad(self, p0, p1, p2, p3, colour: np.ndarray) -> None:
        """A quad p0..p3, counterclockwise seen from the side it faces."""
        pts = np.array([p0, p1, p2, p0, p2, p3], dtype=np.float64)
        self._append(pts, colour, np.zeros(2, dtype=np.int64))

    def box(self, lo, hi, colour: np.ndarray, skip: Sequence[str] = (), faces: dict | None = None) -> None:
        """An axis-aligned box from corner ``lo`` to ``hi`` (x, y, z metres); ``skip`` names hidden faces."""
        (x0, y0, z0), (x1, y1, z1) = lo, hi
        if x1 - x0 < 1e-5 or y1 - y0 < 1e-5 or z1 - z0 < 1e-5:
            return
        corners = np.where(_CORNER_BITS, (x1, y1, z1), (x0, y0, z0))
        names, idx = _box_faces(tuple(skip))
        tris = corners[idx]
        cols = np.array([faces.get(n, colour) if faces else colour for n in names], dtype=np.float64)
        self._append(tris, np.repeat(cols, 2, axis=0), np.repeat(np.arange(len(names)), 2))

    def cylinder(self, cx: float, cy: float, z0: float, z1: float, radius: float, colour: np.ndarray,
                 segments: int = 12, top: np.ndarray | None = None, bottom: bool = False, phase: float = 0.0) -> None:
        """A vertical prism of ``segments`` sides approximating a cylinder; ``top`` colours its top cap."""
        a = phase + np.arange(segments + 1) * (2 * np.pi / segments)
        x, y = cx + radius * np.cos(a), cy + radius * np.sin(a)
        p = lambda i, z: (x[i], y[i], z)  # noqa: E731
        tris, groups, cols = [], [], []
        for i in range(segments):
            tris += [p(i, z0), p(i + 1, z0), p(i + 1, z1), p(i, z0), p(i + 1, z1), p(i, z1)]
            groups += [i, i]
            cols += [colour, colour]
        top_colour = colour if top is None else top
        for i in range(segments):
            tris += [(cx, cy, z1), p(i, z1), p(i + 1, z1)]
            groups.append(segments)
            cols.append(top_colour)
            if bottom:
                tris += [(cx, cy, z0), p(i + 1, z0), p(i, z0)]
                groups.append(segments + 1)
                cols.append(colour)
        self._append(np.array(tris), np.array(cols), np.array(groups))

    def add(self, other: _MeshBuilder, yaw: float = 0.0, offset: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
        """Append ``other`` rotated by ``yaw`` (radians, about z) then moved by ``offset``."""
        if not other._tris:
            return
        c, s = math.cos(yaw), math.sin(yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        for tris, cols, groups in zip(other._tris, other._cols, other._groups):
            self._tris.append(tris @ rot.T + np.asarray(offset, dtype=np.float64))
            self._cols.append(cols)
            self._groups.append(groups + self.num_groups)
        self.num_groups += other.num_groups
        self._footprints.clear()

    def footprint(self, yaw: float = 0.0, min_z: float = 0.02) -> Rect:
        """Top-down bounding rectangle after rotating by ``yaw``, of the parts above ``min_z`` (rugs don't count)."""
        key = (round(yaw, 9), min_z)
        if key not in self._footprints:
            tris = np.concatenate(self._tris)
            pts = tris[tris[:, :, 2].max(axis=1) > min_z].reshape(-1, 3)
            c, s = math.cos(yaw), math.sin(yaw)
            x = c * pts[:, 0] - s * pts[:, 1]
            y = s * pts[:, 0] + c * pts[:, 1]
            self._footprints[key] = Rect(float(x.min()), float(y.min()), float(x.max()), float(y.max()))
        return self._footprints[key]

    def top(self) -> float:
        """Height of the highest vertex, metres."""
        return float(max(t[:, :, 2].max() for t in self._tris))

    def to_trimesh(self, rng: np.random.Generator) -> trimesh.Trimesh:
        """One mesh with shading and per-face jitter baked into (3F, 4) uint8 vertex colours."""
        tris = np.concatenate(self._tris)
        base = np.concatenate(self._cols)
        groups = np.concatenate(self._groups)
        normals = np.cross(tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0])
        length = np.linalg.norm(normals, axis=1)
        keep = length > 1e-10
        tris, base, groups, normals = tris[keep], base[keep], groups[keep], normals[keep] / length[keep, None]
        shade = 0.55 + 0.45 * np.abs(normals @ LIGHT_DIRECTION)
        shade = np.where(normals[:, 2] < -0.5, 0.7 * shade, shade)
        brightness = 1.0 + np.clip(rng.normal(0.0, 0.025, self.num_groups), -0.06, 0.06)
        tint = np.clip(rng.normal(0.0, 0.008, (self.num_groups, 3)), -0.02, 0.02)
        rgb = base * (shade * brightness[groups])[:, None] + tint[groups]
        rgba = np.concatenate([np.clip(np.round(rgb * 255), 0, 255), np.full((len(rgb), 1), 255.0)], axis=1)
        faces = np.arange(3 * len(tris), dtype=np.int64).reshape(-1, 3)
        return trimesh.Trimesh(
            vertices=tris.reshape(-1, 3),
            faces=faces,
            vertex_colors=np.repeat(rgba.astype(np.uint8), 3, axis=0),
            process=False,
        )


# --------------------------------------------------------------------------------------------
# Per-space colours
# --------------------------------------------------------------------------------------------
@dataclass
class _Style:
    """A space's colours (floats 0–1), drawn from its palette with a small per-space variation."""

    wall: np.ndarray
    floor: np.ndarray
    floor_alt: np.ndarray
    pattern: str
    tile: float
    trim: np.ndarray
    accent: np.ndarray
    wood: np.ndarray
    metal: np.ndarray
    upholstery: list[np.ndarray]
    """Seat colours furniture picks from."""


_BOOK_COLOURS = [_rgb(c) for c in ((150, 30, 30), (30, 60, 130), (30, 100, 60), (200, 160, 40), (230, 230, 220),
                                   (40, 40, 40), (120, 60, 120), (200, 90, 30), (90, 140, 180), (160, 150, 120))]
_POSTER_COLOURS = [_rgb(c) for c in ((230, 70, 60), (40, 120, 200), (250, 200, 50), (60, 170, 100), (240, 240, 235),
                                     (30, 30, 40), (240, 130, 40), (140, 80, 170), (0, 160, 170))]
_GREENS = [_rgb(c) for c in ((52, 110, 48), (70, 130, 60), (40, 90, 50), (90, 140, 70))]
_EXTERIOR = _rgb((168, 164, 156))
_WALL_TOP = _rgb((205, 205, 200))


def _style(palette: PaletteConfig, rng: np.random.Generator) -> _Style:
    def vary(colour: Sequence[int], amount: float = 0.03) -> np.ndarray:
        return np.clip(_rgb(colour) * (1 + rng.uniform(-amount, amount)) + rng.uniform(-0.01, 0.01, 3), 0, 1)

    accent = vary(palette.accent)
    floor_alt = palette.floor_alt if palette.floor_alt is not None else tuple(int(v * 0.85) for v in palette.floor)
    return _Style(
        wall=vary(palette.wall), floor=vary(palette.floor), floor_alt=vary(floor_alt),
        pattern=palette.floor_pattern, tile=palette.tile, trim=vary(palette.trim), accent=accent,
        wood=vary(palette.wood), metal=vary(palette.metal),
        upholstery=[accent, accent * 0.65, _rgb((78, 80, 86)), _rgb((44, 44, 50)), np.clip(accent * 0.5 + 0.35, 0, 1)],
    )


# --------------------------------------------------------------------------------------------
# Floors, walls, doors
# --------------------------------------------------------------------------------------------
def _build_floor(b: _MeshBuilder, space: SpaceConfig, st: _Style, thickness: float, rng: np.random.Generator) -> None:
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


def _build_walls(b: _MeshBuilder, layout: LayoutConfig, doors: list[_Door], styles: list[_Style]) -> None:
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
    openings: dict[tuple[str, float], list[_Door]] = defaultdict(list)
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
            if q - p < _EPS or not is_wall(line, 0.5 * (p + q)):
                continue
            ends = [p, q]
            caps: dict[int, np.ndarray] = {}
            for k, (e, outward) in enumerate(((p, -1.0), (q, 1.0))):
                perp = ("v" if orient == "h" else "h", key(e))
                crossing = is_wall(perp, c - 1e-4) or is_wall(perp, c + 1e-4)
                continues = is_wall(line, e + outward * 1e-4)
                jamb = next((d for d in openings.get(line, []) if abs(e - d.lo) < _EPS or abs(e - d.hi) < _EPS), None)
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
                    faces[cap_names[k]] = caps[k] if caps[k] is not None else colour_at(*cap_probe[k])
            b.box(lo, hi, _EXTERIOR, skip=skip, faces=faces)

    for door in doors:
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


# --------------------------------------------------------------------------------------------
# Things on walls: baseboards, door frames, posters, boards, pictures, windows
# --------------------------------------------------------------------------------------------
def _side_span(inner: Rect, side: str) -> tuple[float, float]:
    """The along-wall extent of a side of the inner floor."""
    return (inner.x0, inner.x1) if side in ("S", "N") else (inner.y0, inner.y1)


def _wall_box(b: _MeshBuilder, inner: Rect, side: str, u0: float, u1: float, z0: float, z1: float,
              d0: float, d1: float, colour: np.ndarray) -> None:
    """A box on the inner face of ``side``: along the wall u0..u1, height z0..z1, depth d0..d1 into the room."""
    if side == "S":
        b.box((u0, inner.y0 + d0, z0), (u1, inner.y0 + d1, z1), colour, skip=("-y", "-z"))
    elif side == "N":
        b.box((u0, inner.y1 - d1, z0), (u1, inner.y1 - d0, z1), colour, skip=("+y", "-z"))
    elif side == "W":
        b.box((inner.x0 + d0, u0, z0), (inner.x0 + d1, u1, z1), colour, skip=("-x", "-z"))
    else:
        b.box((inner.x1 - d1, u0, z0), (inner.x1 - d0, u1, z1), colour, skip=("+x", "-z"))


def _door_frame(b: _MeshBuilder, inner: Rect, side: str, door: _Door, height: float, colour: np.ndarray) -> None:
    fw, depth = 0.07, 0.025
    _wall_box(b, inner, side, door.lo - fw, door.lo, 0.0, height, 0.0, depth, colour)
    _wall_box(b, inner, side, door.hi, door.hi + fw, 0.0, height, 0.0, depth, colour)
    _wall_box(b, inner, side, door.lo - fw, door.hi + fw, height, height + fw, 0.0, depth, colour)


def _decor_item(b: _MeshBuilder, inner: Rect, side: str, kind: str, u0: float, u1: float, z0: float, z1: float,
                rng: np.random.Generator, st: _Style) -> None:
    """Draw one decor item covering u0..u1 × z0..z1 of the wall face, at most DECOR_DEPTH deep."""
    box = lambda a0, a1, h0, h1, d, colour: _wall_box(b, inner, side, a0, a1, h0, h1, 0.0, d, colour)  # noqa: E731
    w, h = u1 - u0, z1 - z0
    if kind == "whiteboard":
        box(u0, u1, z0, z1, 0.015, _rgb((186, 188, 194)))
        box(u0 + 0.03, u1 - 0.03, z0 + 0.03, z1 - 0.03, 0.02, _rgb((246, 246, 244)))
        for _ in range(int(rng.integers(2, 7))):  # marker scribbles
            a = rng.uniform(u0 + 0.1, u1 - 0.4)
            hz = rng.uniform(z0 + 0.12, z1 - 0.12)
            ink = _rgb([(30, 60, 160), (180, 30, 30), (30, 30, 30), (30, 130, 60)][int(rng.integers(4))])
            box(a, a + rng.uniform(0.15, 0.6), hz, hz + 0.02, 0.022, ink)
    elif kind == "poster":
        background = _POSTER_COLOURS[int(rng.integers(len(_POSTER_COLOURS)))]
        box(u0, u1, z0, z1, 0.012, background)
        box(u0 + 0.05, u1 - 0.05, z1 - 0.05 - 0.12 * h, z1 - 0.05, 0.016, st.accent if rng.random() < 0.5 else 1 - background)
        for _ in range(int(rng.integers(1, 4))):
            a0, a1 = sorted(rng.uniform(u0 + 0.05, u1 - 0.05, 2))
            h0, h1 = sorted(rng.uniform(z0 + 0.05, z1 - 0.2 * h, 2))
            if a1 - a0 > 0.05 and h1 - h0 > 0.05:
                box(a0, a1, h0, h1, 0.016, _POSTER_COLOURS[int(rng.integers(len(_POSTER_COLOURS)))])
    elif kind == "picture":
        frame = [_rgb((40, 32, 26)), st.wood * 0.7, _rgb((200, 190, 160))][int(rng.integers(3))]
        box(u0, u1, z0, z1, 0.02, frame)
        sky, ground = _rgb((120, 170, 210)) * rng.uniform(0.8, 1.1), _GREENS[int(rng.integers(len(_GREENS)))] * 1.2
        horizon = z0 + 0.05 + (h - 0.1) * rng.uniform(0.3, 0.6)
        box(u0 + 0.05, u1 - 0.05, horizon, z1 - 0.05, 0.025, np.clip(sky, 0, 1))
        box(u0 + 0.05, u1 - 0.05, z0 + 0.05, horizon, 0.025, np.clip(ground, 0, 1))
        c = rng.uniform(u0 + 0.15, u1 - 0.15)
        box(c - 0.06, c + 0.06, horizon, horizon + rng.uniform(0.08, 0.25), 0.027, _rgb((90, 70, 60)))
    elif kind == "noticeboard":
        box(u0, u1, z0, z1, 0.015, st.wood * 0.75)
        box(u0 + 0.04, u1 - 0.04, z0 + 0.04, z1 - 0.04, 0.02, _rgb((186, 142, 92)))
        papers = [_rgb(c) for c in ((245, 245, 240), (250, 240, 140), (250, 190, 200), (180, 220, 250))]
        for _ in range(int(rng.integers(4, 10))):
            pw, ph = rng.uniform(0.12, 0.25), rng.uniform(0.15, 0.3)
            a = rng.uniform(u0 + 0.06, max(u0 + 0.07, u1 - 0.06 - pw))
            hz = rng.uniform(z0 + 0.06, max(z0 + 0.07, z1 - 0.06 - ph))
            box(a, min(a + pw, u1 - 0.05), hz, min(hz + ph, z1 - 0.05), 0.024, papers[int(rng.integers(len(papers)))])
    elif kind == "window":
        white = _rgb((236, 236, 232))
        box(u0, u1, z0, z1, 0.02, white)
        glass = _rgb((160, 196, 222)) * rng.uniform(0.9, 1.05)
        panes = max(1, int(round(w / 0.7)))
        pw = (w - 0.06 * (panes + 1)) / panes
        for k in range(panes):
            a = u0 + 0.06 + k * (pw + 0.06)
            box(a, a + pw, z0 + 0.06, z1 - 0.06, 0.025, np.clip(glass, 0, 1))
        box(u0 - 0.03, u1 + 0.03, z0 - 0.04, z0, 0.03, white)  # sill
    elif kind == "sign":
        box(u0, u1, z0, z1, 0.015, st.accent)
        box(u0 + 0.04, u1 - 0.04, z0 + 0.5 * h - 0.015, z0 + 0.5 * h + 0.015, 0.02, _rgb((245, 245, 245)))
    elif kind == "clock":
        box(u0, u1, z0, z1, 0.02, _rgb((30, 30, 30)))
        box(u0 + 0.03, u1 - 0.03, z0 + 0.03, z1 - 0.03, 0.025, _rgb((245, 245, 240)))
        m = 0.5 * (u0 + u1)
        box(m - 0.008, m + 0.008, z0 + 0.5 * h, z1 - 0.06, 0.028, _rgb((20, 20, 20)))


_DECOR = {
    # kind: (width range, height range, bottom range) in metres
    "whiteboard": ((1.2, 1.8), (0.9, 1.1), (0.9, 1.0)),
    "poster": ((0.45, 0.7), (0.6, 0.9), (1.1, 1.35)),
    "picture": ((0.5, 1.0), (0.4, 0.7), (1.3, 1.5)),
    "noticeboard": ((0.9, 1.4), (0.6, 0.9), (1.0, 1.2)),
    "window": ((1.0, 2.0), (1.1, 1.3), (0.9, 0.9)),
    "sign": ((0.3, 0.5), (0.12, 0.18), (1.6, 1.7)),
    "clock": ((0.3, 0.3), (0.3, 0.3), (1.85, 1.9)),
}
_DECOR_WEIGHTS = {
    "room": {"whiteboard": 3, "poster": 3, "picture": 2, "noticeboard": 2, "clock": 0.5},
    "corridor": {"poster": 3, "picture": 2, "noticeboard": 2, "sign": 2},
    "hall": {"picture": 3, "poster": 2, "noticeboard": 1, "sign": 1, "clock": 0.5},
}
_DECOR_RATE = {"none": 0.0, "some": 0.3, "many": 0.6}
"""Decor items per metre of wall."""


def _decorate(b: _MeshBuilder, layout: LayoutConfig, si: int, doors: list[_Door], blocked: dict[str, list],
              st: _Style, rng: np.random.Generator) -> None:
    """Baseboards and door frames, then windows on outside walls and posters/boards on the others.

    ``blocked[side]`` lists (u0, u1, top) spans of furniture standing against that side.
    """
    space = layout.spaces[si]
    t = layout.wall_thickness
    inner = _inner(space, t)
    my_doors = [d for d in doors if si in d.spaces]
    for side in _SIDES:
        lo, hi = _side_span(inner, side)
        gaps = sorted((d.lo - 0.07, d.hi + 0.07) for d in my_doors if _door_side(d, space) == side)
        u = lo
        for g0, g1 in gaps + [(hi, hi)]:
            if g0 - u > 0.01:
                _wall_box(b, inner, side, u, g0, 0.0, 0.08, 0.0, 0.012, st.trim)
            u = g1
    for d in my_doors:
        side = _door_side(d, space)
        _door_frame(b, inner, side, d, layout.door_height, st.trim)
        if space.kind == "corridor" and layout.door_height + 0.4 < layout.wall_height:  # a room-number plate
            _decor_item(b, inner, side, "sign", d.at - 0.18, d.at + 0.18, layout.door_height + 0.15,
                        layout.door_height + 0.3, rng, st)
    if space.decor == "none":
        return

    def outside(side: str, u: float) -> bool:
        """Whether the wall at ``u`` on ``side`` faces the outside of the building."""
        x0, y0, x1, y1 = space.box
        probe = {"S": (u, y0 - t), "N": (u, y1 + t), "W": (x0 - t, u), "E": (x1 + t, u)}[side]
        return not any(Rect(*s.box).contains(*probe) for s in layout.spaces)

    ceiling = min(2.2, layout.wall_height - 0.2)
    for side in _SIDES:
        lo, hi = _side_span(inner, side)
        taken = [(d.lo - 0.35, d.hi + 0.35) for d in my_doors if _door_side(d, space) == side]
        tall = [(u0, u1, top) for u0, u1, top in blocked.get(side, [])]
        length = hi - lo
        wanted = rng.poisson(length * _DECOR_RATE[space.decor])
        windows = space.kind != "corridor" and outside(side, 0.5 * (lo + hi))
        kinds = list(_DECOR_WEIGHTS[space.kind])
        weights = np.array([_DECOR_WEIGHTS[space.kind][k] for k in kinds], dtype=float)
        plan = ["window"] * int(length // 2.6) if windows else []
        plan += [kinds[i] for i in rng.choice(len(kinds), size=wanted, p=weights / weights.sum())]
        for kind in plan:
            (w0, w1), (h0, h1), (z0, z1) = _DECOR[kind]
            for _ in range(12):
                w, h, z = rng.uniform(w0, w1), rng.uniform(h0, h1), rng.uniform(z0, z1)
                top = min(z + h, ceiling + (0.3 if kind == "window" else 0.0), layout.wall_height - 0.1)
                if top - z < 0.1 or length - 0.6 < w:
                    continue
                u0 = rng.uniform(lo + 0.3, hi - 0.3 - w)
                u1 = u0 + w
                if any(u0 < b1 + 0.15 and b0 < u1 + 0.15 for b0, b1 in taken):
                    continue
                if any(u0 < f1 and f0 < u1 and z < ftop + 0.1 for f0, f1, ftop in tall):
                    continue
                if kind == "window" and not (outside(side, u0) and outside(side, u1)):
                    continue
                _decor_item(b, inner, side, kind, u0, u1, z, top, rng, st)
                taken.append((u0, u1))
                break


# --------------------------------------------------------------------------------------------
# Furniture (paper Fig. 8: tables and chairs, trash cans, office chairs — and the rest of an office)
# Each factory builds one group in a local frame: centred on x = 0, standing on z = 0, its back
# (the side that goes against a wall) towards +y and its front towards -y.
# --------------------------------------------------------------------------------------------
def _chair(rng: np.random.Generator, seat: np.ndarray, frame: np.ndarray) -> _MeshBuilder:
    b = _MeshBuilder()
    s, h, leg = 0.44, 0.46, 0.03
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (s / 2 - 0.025), sy * (s / 2 - 0.025)
            b.box((x - leg / 2, y - leg / 2, 0.0), (x + leg / 2, y + leg / 2, h - 0.04), frame)
    b.box((-s / 2, -s / 2, h - 0.04), (s / 2, s / 2, h), seat)
    for sx in (-1, 1):
        x = sx * (s / 2 - 0.025)
        b.box((x - leg / 2, s / 2 - 0.04, h), (x + leg / 2, s / 2 - 0.01, h + 0.42), frame)
    b.box((-s / 2 + 0.005, s / 2 - 0.045, h + 0.18), (s / 2 - 0.005, s / 2 - 0.005, h + 0.42), seat)
    return b


def _office_chair(rng: np.random.Generator, seat: np.ndarray, frame: np.ndarray) -> _MeshBuilder:
    b = _MeshBuilder()
    dark = _rgb((28, 28, 30))
    phase = rng.uniform(0, 2 * np.pi)
    for k in range(5):
        arm = _MeshBuilder()
        arm.box((0.04, -0.025, 0.05), (0.3, 0.025, 0.09), frame)
        arm.box((0.26, -0.02, 0.0), (0.31, 0.02, 0.05), dark)
        b.add(arm, yaw=phase + 2 * np.pi * k / 5)
    b.cylinder(0.0, 0.0, 0.045, 0.095, 0.07, frame, segments=8)
    b.cylinder(0.0, 0.0, 0.095, 0.43, 0.028, _rgb((150, 150, 155)), segments=8)
    b.box((-0.24, -0.23, 0.43), (0.24, 0.23, 0.51), seat)
    b.box((-0.03, 0.2, 0.46), (0.03, 0.245, 0.64), frame)
    b.box((-0.22, 0.215, 0.6), (0.22, 0.28, 1.02), seat)
    if rng.random() < 0.6:
        for sx in (-1, 1):
            b.box((sx * 0.25 - 0.015, -0.05, 0.51), (sx * 0.25 + 0.015, 0.1, 0.66), frame)
            b.box((sx * 0.25 - 0.035, -0.12, 0.66), (sx * 0.25 + 0.035, 0.14, 0.69), dark)
    return b


def _seating(rng: np.random.Generator, st: _Style) -> Callable[[], _MeshBuilder]:
    """A factory of matching chairs for one group (all the same model and colour)."""
    seat = st.upholstery[int(rng.integers(len(st.upholstery)))]
    if rng.random() < 0.45:
        return lambda: _office_chair(rng, seat, st.metal)
    frame = st.metal if rng.random() < 0.6 else st.wood * 0.7
    seat = seat if rng.random() < 0.7 else st.wood
    return lambda: _chair(rng, seat, frame)


def _table(b: _MeshBuilder, w: float, d: float, top: np.ndarray, legs: np.ndarray, height: float = 0.75) -> None:
    b.box((-w / 2, -d / 2, height - 0.03), (w / 2, d / 2, height), top)
    leg = 0.05
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (w / 2 - 0.05 - leg / 2), sy * (d / 2 - 0.05 - leg / 2)
            b.box((x - leg / 2, y - leg / 2, 0.0), (x + leg / 2, y + leg / 2, height - 0.03), legs)


def _table_group(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    """A meeting table with chairs along its long sides (and sometimes its ends)."""
    b = _MeshBuilder()
    w, d = float(rng.choice([1.2, 1.4, 1.6, 1.8, 2.0, 2.4])), float(rng.choice([0.8, 0.9, 1.0]))
    _table(b, w, d, st.wood, st.metal if rng.random() < 0.6 else st.wood * 0.8)
    chair = _seating(rng, st)
    n = max(1, int(w // 0.65))
    for side in (-1, 1):
        for i in range(n):
            if rng.random() < 0.15:
                continue
            x = (i + 0.5) * w / n - w / 2 + rng.uniform(-0.04, 0.04)
            y = side * (d / 2 + 0.16 + rng.uniform(-0.04, 0.3))
            b.add(chair(), yaw=(0.0 if side > 0 else np.pi) + rng.uniform(-0.15, 0.15), offset=(x, y, 0.0))
    if w >= 1.6:
        for side in (-1, 1):
            if rng.random() < 0.4:
                x = side * (w / 2 + 0.16 + rng.uniform(0.0, 0.25))
                b.add(chair(), yaw=-side * np.pi / 2 + rng.uniform(-0.15, 0.15), offset=(x, 0.0, 0.0))
    return b


def _round_table_group(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    b = _MeshBuilder()
    r = rng.uniform(0.45, 0.6)
    b.cylinder(0.0, 0.0, 0.0, 0.03, 0.25, st.metal, segments=10)
    b.cylinder(0.0, 0.0, 0.03, 0.72, 0.04, st.metal, segments=8)
    b.cylinder(0.0, 0.0, 0.72, 0.75, r, st.wood, segments=16)
    chair = _seating(rng, st)
    k = int(rng.integers(2, 5))
    phase = rng.uniform(0, 2 * np.pi)
    for i in range(k):
        a = phase + 2 * np.pi * i / k + rng.uniform(-0.2, 0.2)
        dist = r + 0.12 + rng.uniform(0.0, 0.25)
        b.add(chair(), yaw=a - np.pi / 2, offset=(dist * np.cos(a), dist * np.sin(a), 0.0))
    return b


def _desk(b: _MeshBuilder, rng: np.random.Generator, st: _Style, w: float, d: float) -> None:
    """A desk with side panels, a modesty panel, a drawer pedestal, a monitor and a keyboard."""
    h = 0.74
    top = st.wood
    body = st.wood * 0.85 if rng.random() < 0.5 else st.metal
    b.box((-w / 2, -d / 2, h - 0.03), (w / 2, d / 2, h), top)
    for sx in (-1, 1):
        x = sx * (w / 2 - 0.015)
        b.box((x - 0.015, -d / 2 + 0.03, 0.0), (x + 0.015, d / 2 - 0.02, h - 0.03), body)
    b.box((-w / 2 + 0.03, d / 2 - 0.06, 0.3), (w / 2 - 0.03, d / 2 - 0.04, h - 0.03), body)
    side = 1 if rng.random() < 0.5 else -1
    px0, px1 = sorted((side * (w / 2 - 0.035), side * (w / 2 - 0.45)))
    b.box((px0, -d / 2 + 0.06, 0.0), (px1, d / 2 - 0.08, 0.62), body)
    for k in range(3):
        z0 = 0.04 + k * 0.195
        b.box((px0 + 0.01, -d / 2 + 0.05, z0), (px1 - 0.01, -d / 2 + 0.06, z0 + 0.18), body * 1.1)
        m = 0.5 * (px0 + px1)
        b.box((m - 0.06, -d / 2 + 0.035, z0 + 0.13), (m + 0.06, -d / 2 + 0.05, z0 + 0.15), _rgb((170, 170, 170)))
    dark, screen = _rgb((30, 30, 32)), _rgb((40, 60, 96)) * rng.uniform(0.7, 1.3)
    for mx in ([0.0] if rng.random() < 0.7 or w < 1.4 else [-0.3, 0.3]):
        mx += rng.uniform(-0.1, 0.1)
        b.box((mx - 0.1, 0.05, h), (mx + 0.1, 0.25, h + 0.015), dark)
        b.box((mx - 0.02, 0.17, h + 0.015), (mx + 0.02, 0.2, h + 0.16), dark)
        b.box((mx - 0.28, 0.12, h + 0.12), (mx + 0.28, 0.16, h + 0.46), dark)
        b.box((mx - 0.26, 0.112, h + 0.14), (mx + 0.26, 0.12, h + 0.44), np.clip(screen, 0, 1), skip=("+y",))
    kx = rng.uniform(-0.1, 0.1)
    b.box((kx - 0.22, -0.2, h), (kx + 0.22, -0.05, h + 0.02), _rgb((60, 60, 64)))
    if rng.random() < 0.6:  # papers
        px = rng.uniform(-w / 2 + 0.15, w / 2 - 0.35)
        b.box((px, -d / 2 + 0.08, h), (px + 0.21, -d / 2 + 0.38, h + 0.01), _rgb((240, 240, 236)))


def _desk_station(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    """A desk against a wall with an office chair in front of it."""
    b = _MeshBuilder()
    w, d = float(rng.choice([1.2, 1.4, 1.6])), float(rng.choice([0.7, 0.8]))
    _desk(b, rng, st, w, d)
    seat = st.upholstery[int(rng.integers(len(st.upholstery)))]
    b.add(_office_chair(rng, seat, st.metal), yaw=np.pi + rng.uniform(-0.5, 0.5),
          offset=(rng.uniform(-0.2, 0.2), -d / 2 - rng.uniform(0.05, 0.4), 0.0))
    return b


def _desk_island(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    """Two or four desks back to back with a divider panel, each with its chair."""
    b = _MeshBuilder()
    w, d = float(rng.choice([1.2, 1.4])), 0.7
    columns = [0.0] if rng.random() < 0.5 else [-w / 2, w / 2]
    for x in columns:
        for yaw, y in ((0.0, -d / 2 - 0.02), (np.pi, d / 2 + 0.02)):
            station = _desk_station(rng, st)
            b.add(station, yaw=yaw, offset=(x, y, 0.0))
    span = w * len(columns)
    b.box((-span / 2, -0.02, 0.0), (span / 2, 0.02, 1.15), st.accent * 0.6 + 0.25)
    return b


def _bookshelf(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    b = _MeshBuilder()
    w, d, h, t = float(rng.choice([0.8, 1.0, 1.2])), rng.uniform(0.3, 0.4), rng.uniform(1.8, 2.1), 0.02
    frame = st.wood if rng.random() < 0.7 else _rgb((225, 225, 220))
    b.box((-w / 2, -d / 2, 0.0), (-w / 2 + t, d / 2, h), frame)
    b.box((w / 2 - t, -d / 2, 0.0), (w / 2, d / 2, h), frame)
    b.box((-w / 2 + t, -d / 2, h - t), (w / 2 - t, d / 2, h), frame)
    b.box((-w / 2 + t, d / 2 - 0.01, 0.0), (w / 2 - t, d / 2, h - t), frame * 0.8)
    b.box((-w / 2 + t, -d / 2 + 0.02, 0.0), (w / 2 - t, d / 2 - 0.01, 0.08), frame * 0.7)
    shelves = int(rng.integers(4, 6))
    levels = np.linspace(0.08, h - t, shelves + 1)
    for k, (z_lo, z_hi) in enumerate(zip(levels[:-1], levels[1:])):
        if 0 < k:
            b.box((-w / 2 + t, -d / 2 + 0.01, z_lo - t), (w / 2 - t, d / 2 - 0.01, z_lo), frame)
        gap = z_hi - z_lo - (t if k < shelves - 1 else 0.0)
        fill = rng.uniform(0.3, 1.0)
        x = -w / 2 + t + 0.01
        while x < -w / 2 + t + (w - 2 * t) * fill - 0.03:
            if rng.random() < 0.06:
                x += rng.uniform(0.05, 0.15)
                continue
            bw = rng.uniform(0.02, 0.06)
            colour = _BOOK_COLOURS[int(rng.integers(len(_BOOK_COLOURS)))] * rng.uniform(0.8, 1.1)
            b.box((x, -d / 2 + 0.03 + rng.uniform(0, 0.03), z_lo), (x + bw, d / 2 - 0.03, z_lo + gap * rng.uniform(0.6, 0.9)),
                  np.clip(colour, 0, 1), skip=("-z", "+y"))
            x += bw + 0.002
    return b


def _cabinet(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    """A tall two-door cabinet, a low sideboard, or a filing cabinet."""
    b = _MeshBuilder()
    style = rng.choice(["tall", "low", "filing"])
    body = [st.metal * 1.6, st.wood, _rgb((222, 220, 212))][int(rng.integers(3))]
    body = np.clip(body, 0, 1)
    handle = _rgb((160, 160, 165))
    if style == "filing":
        w, d, h = 0.47, 0.62, float(rng.choice([0.72, 1.02, 1.32]))
        b.box((-w / 2, -d / 2 + 0.01, 0.0), (w / 2, d / 2, h), body)
        drawers = int(round(h / 0.33))
        for k in range(drawers):
            z0 = 0.03 + k * (h - 0.03) / drawers
            z1 = z0 + (h - 0.03) / drawers - 0.02
            b.box((-w / 2 + 0.015, -d / 2, z0), (w / 2 - 0.015, -d / 2 + 0.01, z1), body * 0.95, skip=("+y",))
            b.box((-0.07, -d / 2 - 0.02, z1 - 0.08), (0.07, -d / 2, z1 - 0.06), handle, skip=("+y",))
        return b
    w, d = float(rng.choice([0.8, 1.0, 1.2])), 0.45
    h = rng.uniform(1.8, 2.0) if style == "tall" else rng.uniform(0.75, 0.95)
    b.box((-w / 2, -d / 2 + 0.02, 0.0), (w / 2, d / 2, h), body)
    for sx in (-1, 1):
        x0, x1 = sorted((sx * 0.004, sx * (w / 2 - 0.01)))
        b.box((x0, -d / 2, 0.06), (x1, -d / 2 + 0.02, h - 0.02), body * 0.93, skip=("+y",))
        hx = sx * 0.04
        b.box((hx - 0.01, -d / 2 - 0.025, h / 2 - 0.08), (hx + 0.01, -d / 2, h / 2 + 0.08), handle, skip=("+y",))
    if style == "low" and rng.random() < 0.7:  # things on top
        for _ in range(int(rng.integers(1, 4))):
            x = rng.uniform(-w / 2 + 0.1, w / 2 - 0.25)
            colour = _BOOK_COLOURS[int(rng.integers(len(_BOOK_COLOURS)))]
            b.box((x, -0.12, h), (x + rng.uniform(0.08, 0.2), 0.15, h + rng.uniform(0.05, 0.3)), colour)
    return b


def _printer(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    b = _MeshBuilder()
    grey, dark = _rgb((214, 214, 210)), _rgb((70, 72, 76))
    b.box((-0.32, -0.3, 0.0), (0.32, 0.32, 0.9), grey)
    b.box((-0.3, -0.28, 0.9), (0.3, 0.3, 1.02), dark)
    b.box((0.1, -0.33, 0.8), (0.3, -0.3, 0.88), _rgb((40, 110, 60)), skip=("+y",))
    for k in range(3):
        b.box((-0.28, -0.31, 0.1 + k * 0.22), (0.28, -0.3, 0.28 + k * 0.22), grey * 0.92, skip=("+y",))
    return b


def _water_cooler(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    b = _MeshBuilder()
    b.box((-0.16, -0.16, 0.0), (0.16, 0.16, 0.95), _rgb((236, 236, 236)))
    b.box((-0.06, -0.17, 0.7), (0.06, -0.16, 0.8), _rgb((50, 90, 170)), skip=("+y",))
    b.cylinder(0.0, 0.0, 0.95, 1.35, 0.13, _rgb((150, 196, 232)), segments=10)
    b.cylinder(0.0, 0.0, 1.35, 1.4, 0.05, _rgb((40, 90, 170)), segments=8)
    return b


def _trash_can(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    b = _MeshBuilder()
    r, h = rng.uniform(0.14, 0.2), rng.uniform(0.35, 0.6)
    colour = [_rgb((60, 60, 64)), _rgb((40, 90, 160)), _rgb((50, 120, 60)), _rgb((170, 170, 170)), st.accent][
        int(rng.integers(5))
    ]
    b.cylinder(0.0, 0.0, 0.0, h, r, colour, segments=12, top=colour * 0.3)
    b.cylinder(0.0, 0.0, h - 0.03, h, r + 0.01, colour * 0.85, segments=12, top=colour * 0.3)
    return b


def _plant(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    b = _MeshBuilder()
    r, h = rng.uniform(0.15, 0.22), rng.uniform(0.3, 0.45)
    pot = [_rgb((176, 96, 60)), _rgb((235, 235, 230)), _rgb((70, 70, 74))][int(rng.integers(3))]
    b.cylinder(0.0, 0.0, 0.0, h, r, pot, segments=10, top=_rgb((70, 50, 35)))
    z = h
    size = rng.uniform(0.28, 0.38)
    for _ in range(int(rng.integers(3, 5))):
        dz = rng.uniform(0.2, 0.35)
        green = _GREENS[int(rng.integers(len(_GREENS)))]
        b.cylinder(rng.uniform(-0.04, 0.04), rng.uniform(-0.04, 0.04), z, z + dz, size, green, segments=7,
                   phase=rng.uniform(0, np.pi))
        z += dz * 0.85
        size *= rng.uniform(0.6, 0.8)
    return b


def _sofa(rng: np.random.Generator, st: _Style, w: float | None = None) -> _MeshBuilder:
    b = _MeshBuilder()
    w = float(rng.choice([1.6, 1.9, 2.2])) if w is None else w
    d = 0.85
    colour = st.upholstery[int(rng.integers(len(st.upholstery)))]
    dark = colour * 0.6
    for sx in (-1, 1):
        for sy in (-1, 1):
            x, y = sx * (w / 2 - 0.06), sy * (d / 2 - 0.06)
            b.box((x - 0.03, y - 0.03, 0.0), (x + 0.03, y + 0.03, 0.1), dark)
    b.box((-w / 2, -d / 2, 0.1), (w / 2, d / 2, 0.4), colour * 0.85)
    b.box((-w / 2, d / 2 - 0.2, 0.4), (w / 2, d / 2, 0.86), colour)
    for sx in (-1, 1):
        x0, x1 = sorted((sx * w / 2, sx * (w / 2 - 0.18)))
        b.box((x0, -d / 2, 0.4), (x1, d / 2 - 0.2, 0.62), colour)
    n = 1 if w < 1.2 else (2 if w < 2.0 else 3)
    span = (w - 0.36 - 0.01 * (n + 1)) / n
    for k in range(n):
        x0 = -w / 2 + 0.185 + k * (span + 0.01)
        b.box((x0, -d / 2 + 0.02, 0.4), (x0 + span, d / 2 - 0.205, 0.5), np.clip(colour * 1.12, 0, 1))
    return b


def _lounge(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    """Sofas or armchairs around a coffee table on a rug."""
    b = _MeshBuilder()
    rug = st.accent * 0.5 + 0.3
    b.quad((-1.4, -1.3, 0.004), (1.4, -1.3, 0.004), (1.4, 1.3, 0.004), (-1.4, 1.3, 0.004), np.clip(rug, 0, 1))
    b.quad((-1.2, -1.1, 0.006), (1.2, -1.1, 0.006), (1.2, 1.1, 0.006), (-1.2, 1.1, 0.006), np.clip(rug * 1.15, 0, 1))
    _table(b, 1.0, 0.55, st.wood * 0.8, st.wood * 0.6, height=0.42)
    b.add(_sofa(rng, st, 1.9), yaw=0.0, offset=(0.0, 0.85, 0.0))
    if rng.random() < 0.5:
        b.add(_sofa(rng, st, 1.9), yaw=np.pi, offset=(0.0, -0.85, 0.0))
    else:
        for x in (-0.5, 0.5):
            b.add(_sofa(rng, st, 0.9), yaw=np.pi + rng.uniform(-0.2, 0.2), offset=(x, -0.9, 0.0))
    return b


def _reception(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    """A reception counter with a desk and chair behind it."""
    b = _MeshBuilder()
    w = rng.uniform(1.8, 2.4)
    b.box((-w / 2, -0.35, 0.0), (w / 2, -0.05, 1.05), st.accent * 0.7)
    b.box((-w / 2 - 0.03, -0.38, 1.05), (w / 2 + 0.03, -0.02, 1.08), st.wood)
    b.box((-w / 2, -0.05, 0.71), (w / 2, 0.45, 0.74), st.wood)
    for sx in (-1, 1):
        x = sx * (w / 2 - 0.02)
        b.box((x - 0.02, -0.05, 0.0), (x + 0.02, 0.45, 0.71), st.wood * 0.8)
    seat = st.upholstery[int(rng.integers(len(st.upholstery)))]
    b.add(_office_chair(rng, seat, st.metal), yaw=rng.uniform(-0.4, 0.4), offset=(rng.uniform(-0.3, 0.3), 0.75, 0.0))
    return b


def _bench(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    b = _MeshBuilder()
    w = rng.uniform(1.2, 1.8)
    b.box((-w / 2, -0.21, 0.4), (w / 2, 0.21, 0.45), st.wood)
    for sx in (-1, 1):
        x = sx * (w / 2 - 0.1)
        b.box((x - 0.025, -0.18, 0.0), (x + 0.025, 0.18, 0.4), st.metal)
    return b


def _vending(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    b = _MeshBuilder()
    body = [_rgb((170, 30, 30)), _rgb((30, 60, 140)), _rgb((40, 40, 44))][int(rng.integers(3))]
    b.box((-0.45, -0.4, 0.0), (0.45, 0.4, 1.85), body)
    b.box((-0.4, -0.41, 0.6), (0.18, -0.4, 1.78), _rgb((214, 226, 236)), skip=("+y",))
    for row in range(5):
        z = 0.68 + row * 0.22
        for col in range(4):
            x = -0.37 + col * 0.135
            colour = _POSTER_COLOURS[int(rng.integers(len(_POSTER_COLOURS)))]
            b.box((x, -0.415, z), (x + 0.1, -0.41, z + 0.14), colour, skip=("+y",))
    b.box((0.24, -0.41, 1.1), (0.4, -0.4, 1.5), _rgb((30, 30, 30)), skip=("+y",))
    b.box((-0.35, -0.41, 0.15), (0.1, -0.4, 0.35), _rgb((20, 20, 20)), skip=("+y",))
    return b


def _boxes(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    """A stack of cardboard boxes."""
    b = _MeshBuilder()
    z = 0.0
    cardboard, tape = _rgb((170, 128, 84)), _rgb((200, 180, 140))
    for _ in range(int(rng.integers(1, 4))):
        w, d, h = rng.uniform(0.4, 0.6), rng.uniform(0.35, 0.5), rng.uniform(0.25, 0.45)
        x, y = rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05)
        b.box((x - w / 2, y - d / 2, z), (x + w / 2, y + d / 2, z + h), cardboard * rng.uniform(0.85, 1.05))
        b.box((x - 0.04, y - d / 2 - 0.002, z + h - 0.002), (x + 0.04, y + d / 2 + 0.002, z + h + 0.002), tape)
        z += h
    return b


def _loose_chair(rng: np.random.Generator, st: _Style) -> _MeshBuilder:
    """A chair left standing in the open, at any angle."""
    b = _MeshBuilder()
    b.add(_seating(rng, st)(), yaw=rng.uniform(0, 2 * np.pi))
    return b


_Factory = Callable[[np.random.Generator, _Style], _MeshBuilder]
_MENUS: dict[str, list[tuple[_Factory, float, str, int]]] = {
    # (factory, weight, placement, most per space): "wall" groups stand against a wall, "centre" in the open
    "room": [
        (_desk_station, 3.0, "wall", 99), (_bookshelf, 2.0, "wall", 99), (_cabinet, 2.0, "wall", 99),
        (_printer, 0.4, "wall", 1), (_trash_can, 0.5, "wall", 3), (_plant, 0.4, "wall", 2),
        (_water_cooler, 0.15, "wall", 1), (_boxes, 0.5, "wall", 3),
        (_table_group, 3.0, "centre", 99), (_desk_island, 2.0, "centre", 99), (_round_table_group, 1.2, "centre", 99),
        (_loose_chair, 0.8, "centre", 4), (_boxes, 0.3, "centre", 2), (_trash_can, 0.3, "centre", 1),
    ],
    "hall": [
        (_sofa, 1.5, "wall", 4), (_bench, 1.0, "wall", 4), (_plant, 1.5, "wall", 4), (_vending, 0.6, "wall", 1),
        (_water_cooler, 0.5, "wall", 1), (_trash_can, 1.0, "wall", 3), (_bookshelf, 0.6, "wall", 3),
        (_cabinet, 0.5, "wall", 3), (_lounge, 2.0, "centre", 2), (_round_table_group, 2.5, "centre", 99),
        (_reception, 0.5, "centre", 1), (_plant, 0.8, "centre", 3),
    ],
    "corridor": [
        (_bench, 1.5, "wall", 99), (_plant, 1.5, "wall", 4), (_trash_can, 1.0, "wall", 3), (_water_cooler, 0.5, "wall", 1),
        (_cabinet, 1.0, "wall", 99), (_vending, 0.4, "wall", 1), (_bookshelf, 0.8, "wall", 99), (_printer, 0.3, "wall", 1),
        (_boxes, 0.3, "wall", 2),
    ],
}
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


def _furnish(b: _MeshBuilder, layout: LayoutConfig, si: int, zones: list[Rect], st: _Style,
             rng: np.random.Generator) -> dict[str, list[tuple[float, float, float]]]:
    """Place furniture groups in space ``si`` out of ``zones``; returns the wall spans they cover, by side.

    Groups are drawn from the space kind's menu until the coverage target is met or placement
    keeps failing. "wall" groups stand 2 cm from a wall, backs to it; "centre" groups anywhere at
    least 5 cm from walls. No two groups come closer than 2 cm, none enters a clear zone, and every
    group must leave the space's ``furniture_gap``-wide passages connected (:class:`_FreeSpace`).
    """
    space = layout.spaces[si]
    inner = _inner(space, layout.wall_thickness)
    target = _COVERAGE[space.furniture] * inner.area * (0.5 if space.kind == "corridor" else 1.0)
    if target <= 0:
        return {}
    menu = _MENUS[space.kind]
    weights = np.array([w for _, w, _, _ in menu])
    counts = np.zeros(len(menu), dtype=int)
    sides = list(_SIDES)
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
                lo, hi = _side_span(inner, side)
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
        for side in _SIDES:  # groups within 10 cm of a wall hide it: no posters behind them
            near = {"S": p.rect.y0 - inner.y0, "N": inner.y1 - p.rect.y1, "W": p.rect.x0 - inner.x0, "E": inner.x1 - p.rect.x1}[side]
            if near < 0.1:
                u0, u1 = (p.rect.x0, p.rect.x1) if side in ("S", "N") else (p.rect.y0, p.rect.y1)
                spans[side].append((u0, u1, p.top))
    return spans


# --------------------------------------------------------------------------------------------
# The building
# --------------------------------------------------------------------------------------------
def build_layout(layout: LayoutConfig, keep_free: Sequence[Sequence[float]] = ()) -> trimesh.Trimesh:
    """Build the layout's mesh: z up, metres, floor top at z = 0, flat-coloured faces.

    ``keep_free`` are (x, y) points (the task's start and goal) that furniture keeps clear of,
    linked to the doors of their space by free lanes (see :func:`keep_clear_zones`). The result
    is deterministic for a given layout and ``keep_free``; its vertex colours are (3F, 4) uint8
    RGBA, the same for the three vertices of each face (faces share no vertices).
    """
    doors = _resolve_doors(layout, layout.source)
    zones = keep_clear_zones(layout, keep_free)
    b = _MeshBuilder()
    styles = [_style(layout.palette(s.palette_name), np.random.default_rng([layout.seed, 1, i]))
              for i, s in enumerate(layout.spaces)]
    for i, space in enumerate(layout.spaces):
        _build_floor(b, space, styles[i], layout.floor_thickness, np.random.default_rng([layout.seed, 2, i]))
    _build_walls(b, layout, doors, styles)
    for i, space in enumerate(layout.spaces):
        mine = [z.rect for z in zones if z.space == space.name]
        spans = _furnish(b, layout, i, mine, styles[i], np.random.default_rng([layout.seed, 3, i]))
        _decorate(b, layout, i, doors, spans, styles[i], np.random.default_rng([layout.seed, 4, i]))
    return b.to_trimesh(np.random.default_rng([layout.seed, 5]))
