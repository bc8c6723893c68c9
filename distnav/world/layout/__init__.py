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
spaces share, from the floor to ``door_height``, with a lintel above it; a door of ``kind: opening``
is open to the wall's full height, with no frame (a corridor junction: two corridor boxes meeting
in an L or a T through an opening nearly as wide as the corridor).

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

The package, one module per job (each imports only the ones before it):

- :mod:`~distnav.world.layout.schema`: the YAML schema (:class:`LayoutConfig` and its parts), :func:`parse_layout`;
- :mod:`~distnav.world.layout.plan`: plan geometry (:class:`Rect`, inner floors, :func:`keep_clear_zones`);
- :mod:`~distnav.world.layout.mesh`: the flat-coloured mesh builder and its baked shading;
- :mod:`~distnav.world.layout.style`: per-space colours drawn from palettes;
- :mod:`~distnav.world.layout.structure`: floors, walls, door openings and lintels;
- :mod:`~distnav.world.layout.decor`: baseboards, door frames and wall decor;
- :mod:`~distnav.world.layout.furniture`: furniture groups and each space kind's menu of them;
- :mod:`~distnav.world.layout.furnish`: furniture placement in free space;
- this module: :func:`build_layout`, which puts them together.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import trimesh

from distnav.world.layout.decor import DECOR_DEPTH, decorate
from distnav.world.layout.furnish import furnish
from distnav.world.layout.mesh import LIGHT_DIRECTION, MeshBuilder
from distnav.world.layout.plan import (
    DOOR_ZONE_DEPTH,
    KEEP_FREE_HALF,
    WALL_CLEARANCE,
    ClearZone,
    Rect,
    keep_clear_zones,
)
from distnav.world.layout.schema import (
    BUILTIN_PALETTES,
    DEFAULT_PALETTE,
    MIN_DOOR_WIDTH,
    Colour,
    DoorConfig,
    LayoutConfig,
    PaletteConfig,
    SpaceConfig,
    parse_layout,
    resolve_doors,
)
from distnav.world.layout.structure import build_floor, build_walls
from distnav.world.layout.style import style

__all__ = [
    "BUILTIN_PALETTES",
    "DECOR_DEPTH",
    "DEFAULT_PALETTE",
    "DOOR_ZONE_DEPTH",
    "KEEP_FREE_HALF",
    "LIGHT_DIRECTION",
    "MIN_DOOR_WIDTH",
    "WALL_CLEARANCE",
    "ClearZone",
    "Colour",
    "DoorConfig",
    "LayoutConfig",
    "PaletteConfig",
    "Rect",
    "SpaceConfig",
    "build_layout",
    "keep_clear_zones",
    "parse_layout",
]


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
    doors = resolve_doors(layout, layout.source)
    zones = keep_clear_zones(layout, keep_free)
    b = MeshBuilder()
    styles = [style(layout.palette(s.palette_name), np.random.default_rng([layout.seed, 1, i]))
              for i, s in enumerate(layout.spaces)]
    for i, space in enumerate(layout.spaces):
        build_floor(b, space, styles[i], layout.floor_thickness, np.random.default_rng([layout.seed, 2, i]))
    build_walls(b, layout, doors, styles)
    for i, space in enumerate(layout.spaces):
        mine = [z.rect for z in zones if z.space == space.name]
        spans = furnish(b, layout, i, mine, styles[i], np.random.default_rng([layout.seed, 3, i]))
        decorate(b, layout, i, doors, spans, styles[i], np.random.default_rng([layout.seed, 4, i]))
    return b.to_trimesh(np.random.default_rng([layout.seed, 5]))
