"""The mesh builder: flat-coloured boxes, quads and prisms, with shading and jitter baked in.

The renderer draws unlit flat colours, so :meth:`MeshBuilder.to_trimesh` bakes simple shading (a
fixed light direction) and a little per-face colour jitter into the vertex colours. Faces share no
vertices: every face is flat-coloured.
"""

from __future__ import annotations

import functools
import math
from typing import Sequence

import numpy as np
import trimesh

from distnav.world.layout.plan import Rect

LIGHT_DIRECTION = np.array([0.35, 0.55, 0.76]) / np.linalg.norm([0.35, 0.55, 0.76])
"""Fixed direction of the baked light (unit vector, world frame)."""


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


def rgb(colour: Sequence[float]) -> np.ndarray:
    """An RGB colour 0–255 as floats 0–1."""
    return np.asarray(colour, dtype=np.float64)[:3] / 255.0


class MeshBuilder:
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
        p = lambda i, z: (float(x[i]), float(y[i]), z)  # noqa: E731
        tris: list[tuple[float, float, float]] = []
        groups, cols = [], []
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

    def add(self, other: MeshBuilder, yaw: float = 0.0, offset: Sequence[float] = (0.0, 0.0, 0.0)) -> None:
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
