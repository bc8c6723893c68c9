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
