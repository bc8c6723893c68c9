"""Small hand-built meshes with known answers, and task files around them, for the tests."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
import yaml


def box(lo, hi, color=(180, 180, 180)) -> trimesh.Trimesh:
    """An axis-aligned box from corner ``lo`` to corner ``hi`` (metres), flat-coloured."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    b = trimesh.creation.box(extents=hi - lo)
    b.apply_translation((lo + hi) / 2)
    b.unmerge_vertices()  # one set of vertices per face: flat colours survive export
    b.visual.vertex_colors = np.tile(np.array([*color, 255], dtype=np.uint8), (len(b.vertices), 1))
    return b


def walls_around(x0, y0, x1, y1, t=0.1, h=3.0, color=(200, 190, 170)) -> list[trimesh.Trimesh]:
    return [
        box([x0 - t / 2, y0 - t / 2, 0], [x1 + t / 2, y0 + t / 2, h], color),
        box([x0 - t / 2, y1 - t / 2, 0], [x1 + t / 2, y1 + t / 2, h], color),
        box([x0 - t / 2, y0, 0], [x0 + t / 2, y1, h], color),
        box([x1 - t / 2, y0, 0], [x1 + t / 2, y1, h], color),
    ]


def two_rooms(door_width: float = 0.9, table: bool = False, gap: float | None = None) -> trimesh.Trimesh:
    """Two 3 × 3 m rooms side by side (x 0–3 and 3–6, y 0–3), a dividing wall at x = 3 with a
    doorway of ``door_width`` centred at y = 1.5. Room A is reddish, room B bluish.

    table: a 0.8 × 0.6 m table top (3 cm thick, at 0.75 m) centred at (1.5, 2.2), no legs.
    gap: instead of the doorway, a gap of this width (for "a 0.3 m gap does not let through").
    """
    width = door_width if gap is None else gap
    parts = [
        box([0, 0, -0.05], [3, 3, 0], (150, 60, 60)),
        box([3, 0, -0.05], [6, 3, 0], (60, 60, 150)),
        *walls_around(0, 0, 6, 3),
        box([2.95, 0, 0], [3.05, 1.5 - width / 2, 3.0], (220, 120, 120)),
        box([2.95, 1.5 + width / 2, 0], [3.05, 3, 3.0], (120, 120, 220)),
        box([0.05, 0.05, 1.0], [0.06, 2.95, 2.0], (240, 200, 40)),  # a poster wall in room A
        box([5.94, 0.05, 1.0], [5.95, 2.95, 2.0], (40, 200, 240)),  # and in room B
    ]
    if table:
        parts.append(box([1.1, 1.9, 0.72], [1.9, 2.5, 0.75], (110, 80, 40)))
    return trimesh.util.concatenate(parts)


def write_task(
    folder: Path,
    mesh: trimesh.Trimesh,
    *,
    name: str = "tiny",
    mesh_name: str = "scene.glb",
    start=(0.6, 1.4, 0.0),
    goal=(5.4, 1.4, 0.0),
    regions=None,
    agent=None,
    extra: dict | None = None,
) -> Path:
    """Export ``mesh`` into ``folder`` and write a task YAML around it; returns the YAML path."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    mesh.export(folder / mesh_name)
    regions = regions or [
        {"name": "room_a", "box": [0, 0, 3, 3]},
        {"name": "room_b", "box": [3, 0, 6, 3]},
    ]
    task = {
        "name": name,
        "scene": {"mesh": mesh_name, "up_axis": "z", "scale": 1.0, "floor_height": 0.0},
        "agent": {"resolution": 32, **(agent or {})},
        "regions": regions,
        "start": list(start),
        "goal": list(goal),
        **(extra or {}),
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(task, sort_keys=False))
    return path


def tiny_room(width: float = 2.0, depth: float = 1.2) -> trimesh.Trimesh:
    """A 2 × 1.2 m room, each wall its own colour: 4 × 2 cells at 0.4 m, 32 poses."""
    t, h = 0.1, 2.5
    return trimesh.util.concatenate([
        box([0, 0, -0.05], [width, depth, 0], (120, 120, 120)),
        box([-t / 2, -t / 2, 0], [width + t / 2, t / 2, h], (200, 40, 40)),
        box([-t / 2, depth - t / 2, 0], [width + t / 2, depth + t / 2, h], (40, 200, 40)),
        box([-t / 2, 0, 0], [t / 2, depth, h], (40, 40, 200)),
        box([width - t / 2, 0, 0], [width + t / 2, depth, h], (220, 220, 40)),
    ])


def tiny_task(folder: Path, regions=None) -> Path:
    """The tiny room as a task YAML at 32²: one region (default), goal in the far corner."""
    return write_task(folder, tiny_room(), name="tiny", mesh_name="room.glb", start=(0.4, 0.4, 0.0),
                      goal=(1.6, 0.8, 0.0), regions=regions or [{"name": "room", "box": [0, 0, 2.0, 1.2]}])


def cached_tiny_task(folder: Path, regions=None):
    """:func:`tiny_task`, loaded, its view cache built → (TaskConfig, the YAML's path): what a worker's envs need."""
    from distnav.config import load_task
    from distnav.env import load_world

    path = tiny_task(folder, regions)
    task = load_task(path)
    load_world(task).ensure_cache("auto")
    return task, path


def distinct_rooms() -> trimesh.Trimesh:
    """The geometry of two_rooms, but every surface of room A is red and of room B blue
    (walls on both sides of the doorway too): regions that look clearly different from any view."""
    red, blue, t, h = (190, 50, 50), (50, 60, 190), 0.1, 3.0
    parts = [
        box([0, 0, -0.05], [3, 3, 0], (150, 60, 60)), box([3, 0, -0.05], [6, 3, 0], (60, 60, 150)),
        box([-t / 2, -t / 2, 0], [3, t / 2, h], red), box([3, -t / 2, 0], [6 + t / 2, t / 2, h], blue),
        box([-t / 2, 3 - t / 2, 0], [3, 3 + t / 2, h], red), box([3, 3 - t / 2, 0], [6 + t / 2, 3 + t / 2, h], blue),
        box([-t / 2, 0, 0], [t / 2, 3, h], red), box([6 - t / 2, 0, 0], [6 + t / 2, 3, h], blue),
        box([2.95, 0, 0], [3.0, 1.05, h], red), box([3.0, 0, 0], [3.05, 1.05, h], blue),
        box([2.95, 1.95, 0], [3.0, 3, h], red), box([3.0, 1.95, 0], [3.05, 3, h], blue),
    ]
    return trimesh.util.concatenate(parts)


def layout_task(folder: Path, name: str, spaces: list[dict], doors: list[dict], start, goal) -> Path:
    """A procedural scene without furniture as a task YAML; its hand-drawn regions are its spaces."""
    folder.mkdir(parents=True, exist_ok=True)
    task = {
        "name": name,
        "scene": {"layout": {"seed": 1, "spaces": [{"furniture": "none", "decor": "none", **s} for s in spaces],
                             "doors": doors}},
        "agent": {"resolution": 16},
        "regions": [{"name": s["name"], "box": s["box"]} for s in spaces],
        "start": list(start), "goal": list(goal),
    }
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(task, sort_keys=False))
    return path


def tiny_two_rooms() -> trimesh.Trimesh:
    """Two tiny rooms side by side (x 0–2 red and 2–4 blue, y 0–1.2), each 4 × 2 cells at 0.4 m, joined by a
    1 m doorway in the wall at x = 2 (both cell rows pass it): the smallest building with a door."""
    t, h = 0.1, 2.5
    red, blue = (200, 50, 50), (50, 60, 200)
    return trimesh.util.concatenate([
        box([0, 0, -0.05], [4, 1.2, 0], (120, 120, 120)),
        box([-t / 2, -t / 2, 0], [2, t / 2, h], red), box([2, -t / 2, 0], [4 + t / 2, t / 2, h], blue),
        box([-t / 2, 1.2 - t / 2, 0], [2, 1.2 + t / 2, h], (220, 200, 40)),
        box([2, 1.2 - t / 2, 0], [4 + t / 2, 1.2 + t / 2, h], (40, 200, 200)),
        box([-t / 2, 0, 0], [t / 2, 1.2, h], (40, 160, 40)), box([4 - t / 2, 0, 0], [4 + t / 2, 1.2, h], (160, 40, 160)),
        box([2 - t / 2, 0, 0], [2 + t / 2, 0.1, h], (90, 90, 90)), box([2 - t / 2, 1.1, 0], [2 + t / 2, 1.2, h], (90, 90, 90)),
    ])


def tiny_two_rooms_task(folder: Path) -> Path:
    """The tiny two rooms as a task YAML at 32², a region per room."""
    return write_task(folder, tiny_two_rooms(), name="tiny2", mesh_name="rooms.glb", start=(0.4, 0.4, 0.0),
                      goal=(3.6, 0.8, 0.0), regions=[{"name": "west", "box": [0, 0, 2, 1.2]},
                                                    {"name": "east", "box": [2, 0, 4, 1.2]}])
