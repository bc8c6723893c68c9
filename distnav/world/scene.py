"""Scene geometry: a task's mesh in the world frame (z up, metres) and its floor height.

Two sources: the procedural generator (:mod:`distnav.world.layout`), whose mesh is written to
``scene.glb``/``scene.obj`` in the world folder, and a user's own ``.obj``/``.ply``/``.glb`` file,
used in place with the task's ``up_axis`` and ``scale``. Both the grid (geometry only) and the
renderer (geometry plus colours and textures) read the same file through the same transform.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from distnav.config import TaskConfig
from distnav.errors import SceneError
from distnav.io import atomic_write
from distnav_runtime.bundle import sha256_of

if TYPE_CHECKING:  # trimesh and the layout generator are imported where a mesh is built or loaded
    import trimesh

MESH_SUFFIXES = (".obj", ".ply", ".glb", ".gltf")
FLOOR_BIN = 0.05
"""Bin width (metres) of the area histogram of up-facing faces used to detect the floor."""


@dataclass
class SceneSource:
    """The mesh file the world is built from and the transform that brings it to the world frame."""

    path: Path
    """Mesh file (.glb, .obj, .ply)."""
    transform: np.ndarray
    """(4, 4) float64: file coordinates → world frame (z up, metres)."""
    sha256: str
    """Hash of the file's bytes (and, for .obj, its .mtl), for cache keys."""


def up_axis_transform(up_axis: str, scale: float) -> np.ndarray:
    """(4, 4) transform from a file with ``up_axis`` ("z" or "y") and units × ``scale`` to z-up metres."""
    transform = np.eye(4)
    if up_axis == "y":
        # Rotate +90° about x: (x, y, z) -> (x, -z, y), so the file's +y becomes +z.
        transform[:3, :3] = [[1, 0, 0], [0, 0, -1], [0, 1, 0]]
    transform[:3, :3] *= scale
    return transform


def export_procedural(mesh: trimesh.Trimesh, folder: Path) -> Path:
    """Write the generated mesh as ``scene.glb`` (rendered) and ``scene.obj`` (for viewers)."""
    glb = folder / "scene.glb"
    atomic_write(glb, lambda tmp: mesh.export(tmp, file_type="glb"))
    obj = folder / "scene.obj"
    if not obj.exists():
        atomic_write(obj, lambda tmp: mesh.export(tmp, file_type="obj", include_color=True))
    return glb


def scene_source(task: TaskConfig, folder: Path | None = None) -> SceneSource:
    """The mesh file for ``task`` (generating it into ``folder`` for a procedural layout)."""
    if task.scene.layout is not None:
        if folder is None:
            raise ValueError("a procedural scene needs the world folder to be generated into")
        glb = folder / "scene.glb"
        if not glb.exists():
            from distnav.world.layout import build_layout, parse_layout

            layout = parse_layout(task.scene.layout, f"{task.source or task.name}: scene.layout")
            mesh = build_layout(layout, keep_free=[tuple(task.start[:2]), tuple(task.goal[:2])])
            export_procedural(mesh, folder)
        # glTF files are y-up on disk; trimesh keeps the coordinates as written, so nothing to undo.
        return SceneSource(glb, np.eye(4), sha256_of(glb))
    path = task.mesh_path()
    if path is None or not path.is_file():
        raise SceneError(f"{path}: mesh file not found (scene.mesh in {task.source or task.name})")
    if path.suffix.lower() not in MESH_SUFFIXES:
        raise SceneError(f"{path}: unsupported mesh format '{path.suffix}' (use .obj, .ply or .glb)")
    parts = [sha256_of(path)] + [sha256_of(mtl) for mtl in obj_material_files(path)]
    sha = parts[0] if len(parts) == 1 else hashlib.sha256("".join(parts).encode()).hexdigest()
    return SceneSource(path, up_axis_transform(task.scene.up_axis, task.scene.scale), sha)


def obj_material_files(path: Path) -> list[Path]:
    """The existing .mtl files an .obj names in its ``mtllib`` lines (read from its first 64 KiB)."""
    if path.suffix.lower() != ".obj":
        return []
    with open(path, "rb") as f:
        head = f.read(1 << 16).decode("utf-8", errors="replace")
    names = [line.split(None, 1)[1].strip() for line in head.splitlines() if line.startswith("mtllib ")]
    return [path.parent / name for name in names if (path.parent / name).is_file()]


def load_geometry(source: SceneSource) -> trimesh.Trimesh:
    """All triangles of the scene in the world frame, as one mesh (visuals dropped)."""
    import trimesh

    try:
        loaded = trimesh.load(str(source.path), force="mesh", process=False, skip_materials=True)
    except Exception as err:  # trimesh raises many types for corrupt files
        raise SceneError(f"{source.path}: cannot read mesh ({type(err).__name__}: {err})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0 or len(loaded.vertices) == 0:
        raise SceneError(f"{source.path}: the file holds no triangles")
    vertices = np.asarray(loaded.vertices, dtype=np.float64)
    if not np.all(np.isfinite(vertices)):
        raise SceneError(f"{source.path}: the mesh has non-finite vertex coordinates")
    mesh = trimesh.Trimesh(vertices=vertices, faces=np.asarray(loaded.faces), process=False)
    mesh.apply_transform(source.transform)
    return mesh


def detect_floor_height(mesh: trimesh.Trimesh) -> float:
    """Floor height (metres): the height of the largest area of up-facing faces in the lower half.

    Tables and shelves also face up, but in a building the floor has more area than any of them.
    """
    normals = mesh.face_normals
    areas = mesh.area_faces
    heights = mesh.triangles_center[:, 2]
    zmin, zmax = mesh.bounds[:, 2]
    up = (normals[:, 2] > 0.9) & (heights <= zmin + 0.5 * (zmax - zmin) + FLOOR_BIN)
    if not np.any(up):
        raise SceneError("no upward-facing surface found to serve as a floor; give scene.floor_height")
    bins = np.floor((heights[up] - zmin) / FLOOR_BIN).astype(np.int64)
    weight = np.bincount(bins, weights=areas[up])
    best = int(np.argmax(weight))
    in_bin = bins == best
    return float(np.average(heights[up][in_bin], weights=areas[up][in_bin] + 1e-12))
