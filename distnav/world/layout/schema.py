"""The YAML schema of a procedural building: palettes, spaces, doors and the layout itself.

:func:`parse_layout` reads a ``scene.layout`` mapping into a :class:`LayoutConfig`, strictly:
unknown keys and inconsistent geometry (overlapping spaces, doors that do not fit a shared wall)
are :class:`~distnav.errors.ConfigError`\\ s naming the key path. Checking a door needs its plan
geometry, so the resolved form of a door (:class:`Door`, :func:`resolve_doors`) lives here too.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal, Sequence

from distnav.config import did_you_mean, from_dict, key_path
from distnav.errors import ConfigError

Colour = tuple[int, int, int]
"""An RGB colour, each component an integer 0–255."""

MIN_DOOR_WIDTH = 0.9
"""Narrowest door opening accepted, metres (a 0.2 m-radius agent needs 0.4 m plus clearance)."""

EPS = 1e-6
"""Geometric tolerance, metres: coordinates closer than this coincide."""


# --------------------------------------------------------------------------------------------
# Configuration
# --------------------------------------------------------------------------------------------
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
                raise ConfigError(f"{key_path(where, name)}: colour components must be integers 0-255, got {list(value)}")
        if not 0.05 <= self.tile <= 5.0:
            raise ConfigError(f"{key_path(where, 'tile')}: must be between 0.05 and 5 m, got {self.tile}")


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
            raise ConfigError(f"{key_path(where, 'name')}: '{self.name}' is not a usable name (letters, digits, '_' and '-')")
        x0, y0, x1, y1 = self.box
        if not (x0 < x1 and y0 < y1):
            raise ConfigError(f"{key_path(where, 'box')}: expected [xmin, ymin, xmax, ymax] with min < max, got {list(self.box)}")
        if min(x1 - x0, y1 - y0) < 1.0:
            raise ConfigError(
                f"{key_path(where, 'box')}: {x1 - x0:g} × {y1 - y0:g} m is too small for a space (at least 1 m each way)"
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
    kind: Literal["door", "opening"] = "door"
    """``door``: an opening up to ``door_height`` with a lintel, frame and threshold; ``opening``: the wall
    is open to its full height with no frame (a corridor junction or an open-plan passage)."""

    def validate(self, where: str) -> None:
        if self.width < MIN_DOOR_WIDTH:
            raise ConfigError(
                f"{key_path(where, 'width')}: {self.width:g} is narrower than {MIN_DOOR_WIDTH} m "
                f"(the 0.4 m-wide agent needs clearance; use a width of at least {MIN_DOOR_WIDTH})"
            )
        if self.between[0] == self.between[1]:
            raise ConfigError(f"{key_path(where, 'between')}: a door must join two different spaces, got {list(self.between)}")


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
            raise ConfigError(f"{key_path(where, key)}: {message}")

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
                fail(f"spaces[{j}].palette", f"unknown palette '{space.palette_name}'{did_you_mean(space.palette_name, known_palettes)}")
            for i in range(j):
                other = self.spaces[i]
                ox, oy = _overlap_1d(space.box[0::2], other.box[0::2]), _overlap_1d(space.box[1::2], other.box[1::2])
                if ox > EPS and oy > EPS:
                    fail(
                        f"spaces[{j}].box",
                        f"space '{space.name}' {list(space.box)} overlaps space '{other.name}' (spaces[{i}]) by "
                        f"{ox:.2f} × {oy:.2f} m; adjacent spaces must only touch along an edge",
                    )
                gap_x, gap_y = -ox, -oy
                for gap, along in ((gap_x, oy), (gap_y, ox)):
                    if EPS < gap < 2 * self.wall_thickness and along > EPS:
                        fail(
                            f"spaces[{j}].box",
                            f"space '{space.name}' is only {gap:.3f} m from space '{other.name}' (spaces[{i}]): their "
                            f"walls would collide; make the edges coincide (a shared wall) or leave at least "
                            f"{2 * self.wall_thickness:g} m",
                        )

        for k, door in enumerate(self.doors):
            for n, name in enumerate(door.between):
                if name not in names:
                    fail(f"doors[{k}].between[{n}]", f"unknown space '{name}'{did_you_mean(name, names)}")
        doors = resolve_doors(self, where)
        for k, placed in enumerate(doors):
            for m in range(k):
                prior = doors[m]
                if prior.orient == placed.orient and abs(prior.c - placed.c) < EPS:
                    if placed.lo < prior.hi + self.wall_thickness and prior.lo < placed.hi + self.wall_thickness:
                        fail(
                            f"doors[{k}].at",
                            f"the door overlaps doors[{m}] in the same wall (openings "
                            f"{placed.lo:g}–{placed.hi:g} and {prior.lo:g}–{prior.hi:g}); "
                            "move one or make them narrower",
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
# Doors resolved to plan geometry
# --------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Door:
    """A door resolved to plan geometry."""

    index: int
    spaces: tuple[int, int]
    orient: str
    """"h": the wall runs along x at y = c; "v": it runs along y at x = c."""
    c: float
    lo: float
    hi: float
    """The opening spans [lo, hi] along the wall."""
    kind: str = "door"
    """"door" (lintel, frame, threshold) or "opening" (open to the wall's full height, no frame)."""

    @property
    def at(self) -> float:
        return 0.5 * (self.lo + self.hi)

    def centre(self) -> tuple[float, float]:
        return (self.at, self.c) if self.orient == "h" else (self.c, self.at)


def resolve_doors(layout: LayoutConfig, where: str) -> list[Door]:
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
                touching = (abs(a[axis + 2] - b[axis]) < EPS and abs(c - a[axis + 2]) < EPS) or (
                    abs(a[axis] - b[axis + 2]) < EPS and abs(c - a[axis]) < EPS
                )
                lo, hi = max(a[along], b[along]), min(a[along + 2], b[along + 2])
                if touching and hi - lo > EPS:
                    shared = (orient, c, lo, hi)
        if shared is None:
            raise ConfigError(
                f"{key_path(where, f'doors[{k}].between')}: spaces '{door.between[0]}' {list(a)} and '{door.between[1]}' "
                f"{list(b)} do not share a wall; a door needs two boxes that touch along an edge"
            )
        orient, c, seg_lo, seg_hi = shared
        axis_name = "x" if orient == "h" else "y"
        lo, hi = door.at - door.width / 2, door.at + door.width / 2
        if lo < seg_lo + t - EPS or hi > seg_hi - t + EPS:
            if seg_hi - seg_lo - 2 * t < door.width:
                hint = f"the shared wall is only {seg_hi - seg_lo:g} m long: too short for a {door.width:g} m door"
            else:
                hint = (
                    f"keep it {t:g} m from the ends: at must be between {seg_lo + t + door.width / 2:g} "
                    f"and {seg_hi - t - door.width / 2:g}"
                )
            raise ConfigError(
                f"{key_path(where, f'doors[{k}].at')}: a {door.width:g} m door centred at {axis_name} = {door.at:g} does not "
                f"fit the wall '{door.between[0]}' and '{door.between[1]}' share ({axis_name} from {seg_lo:g} to "
                f"{seg_hi:g}); {hint}"
            )
        doors.append(Door(k, (ia, ib), orient, float(c), float(lo), float(hi), door.kind))
    return doors
