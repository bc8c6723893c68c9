"""Offscreen rendering of the agent's camera with pyrender (OSMesa or EGL, headless).

The OpenGL platform is fixed for a process the moment PyOpenGL is imported, so
:func:`select_backend` sets ``PYOPENGL_PLATFORM`` before anything imports pyrender, and ``auto``
probes the backends in a short-lived subprocess (a failed probe cannot poison this process). The
choice is stored in the environment, so spawned workers inherit it. A :class:`Renderer` creates
its GL context lazily, on the first render, inside the process that uses it, and frees it in
:meth:`Renderer.close`.

Surfaces are drawn unlit (``RenderFlags.FLAT``): generated scenes carry baked shading in their
vertex colours and scanned meshes (S3DIS) carry it in their textures.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np

from distnav.errors import RenderError

BACKENDS = ("egl", "osmesa")
RENDER_VERSION = 1
"""Bump when rendering changes (camera model, flags), so observation caches are rebuilt."""

_PROBE = """
import os, sys
os.environ["PYOPENGL_PLATFORM"] = sys.argv[1]
import numpy as np, pyrender
scene = pyrender.Scene()
scene.add(pyrender.PerspectiveCamera(yfov=1.0), pose=np.eye(4))
r = pyrender.OffscreenRenderer(8, 8)
r.render(scene, flags=pyrender.RenderFlags.FLAT)
r.delete()
"""


def _probe(backend: str) -> str | None:
    """None when ``backend`` renders in a fresh process, else the last line of its error."""
    env = {**os.environ, "PYOPENGL_PLATFORM": backend}
    try:
        proc = subprocess.run(
            [sys.executable, "-c", _PROBE, backend], env=env, capture_output=True, text=True, timeout=120
        )
    except subprocess.TimeoutExpired:
        return "timed out"
    if proc.returncode == 0:
        return None
    lines = [line for line in proc.stderr.strip().splitlines() if line.strip()]
    return lines[-1] if lines else f"exit status {proc.returncode}"


def select_backend(backend: str = "auto") -> str:
    """Choose and fix the OpenGL platform for this process: ``egl``, ``osmesa`` or ``auto``.

    ``auto`` keeps a platform already chosen in this process (``PYOPENGL_PLATFORM``), else uses
    the first of EGL, OSMesa that works. Raises :class:`RenderError` when none does.
    """
    backend = backend.lower()
    if backend not in ("auto",) + BACKENDS:
        raise RenderError(f"unknown render backend '{backend}': use egl, osmesa or auto")
    chosen = os.environ.get("PYOPENGL_PLATFORM")
    if "OpenGL" in sys.modules and chosen and backend != "auto" and chosen != backend:
        raise RenderError(
            f"this process already renders with '{chosen}'; the backend '{backend}' needs a new process"
        )
    if backend == "auto":
        if chosen in BACKENDS and os.environ.get("DISTNAV_BACKEND_OK") == chosen:
            return chosen
        failures = []
        for candidate in ([chosen] if chosen in BACKENDS else []) + [b for b in BACKENDS if b != chosen]:
            error = _probe(candidate)
            if error is None:
                backend = candidate
                break
            failures.append(f"{candidate}: {error}")
        else:
            raise RenderError(
                "no working OpenGL backend for headless rendering ("
                + "; ".join(failures)
                + "). Install Debian's libosmesa6 (OSMesa) or libegl-mesa0 (EGL), or run `make install`"
            )
    os.environ["PYOPENGL_PLATFORM"] = backend
    os.environ["DISTNAV_BACKEND_OK"] = backend
    return backend


def camera_pose(x: float, y: float, z: float, theta: float) -> np.ndarray:
    """(4, 4) camera-to-world matrix for a camera at (x, y, z) looking along heading ``theta``.

    pyrender cameras look down their −z axis with +y up; the world is z up.
    """
    c, s = np.cos(theta), np.sin(theta)
    pose = np.eye(4)
    pose[:3, 0] = [s, -c, 0.0]  # camera right
    pose[:3, 1] = [0.0, 0.0, 1.0]  # camera up
    pose[:3, 2] = [-c, -s, 0.0]  # camera back (it looks along −z)
    pose[:3, 3] = [x, y, z]
    return pose


class Renderer:
    """Renders (H, W, 3) uint8 RGB views of one scene from agent poses.

    The mesh file is loaded and the GL context created on the first :meth:`render` call, in the
    calling process. Call :meth:`close` (or use it as a context manager) to free the context.
    """

    def __init__(
        self,
        mesh_path: Path | str,
        transform: np.ndarray,
        camera_height: float,
        fov_deg: float,
        resolution: int,
        backend: str = "auto",
    ):
        self.mesh_path = Path(mesh_path)
        self.transform = np.asarray(transform, dtype=np.float64)
        self.camera_height = float(camera_height)
        self.fov = np.deg2rad(fov_deg)
        self.resolution = int(resolution)
        self.requested_backend = backend
        self.backend: str | None = None
        self._renderer: Any = None  # pyrender's (untyped) renderer, scene and camera node, made by _open
        self._scene: Any = None
        self._camera_node: Any = None

    def _open(self) -> None:
        self.backend = select_backend(self.requested_backend)
        import pyrender
        import trimesh

        try:
            loaded = trimesh.load(str(self.mesh_path), process=False)
        except Exception as err:
            raise RenderError(f"{self.mesh_path}: cannot load mesh for rendering ({err})") from None
        scene = pyrender.Scene(bg_color=[0.0, 0.0, 0.0, 1.0], ambient_light=[1.0, 1.0, 1.0])
        if isinstance(loaded, trimesh.Scene):
            for node in loaded.graph.nodes_geometry:
                node_transform, geometry_name = loaded.graph[node]
                geometry = loaded.geometry[geometry_name]
                if isinstance(geometry, trimesh.Trimesh) and len(geometry.faces):
                    scene.add(pyrender.Mesh.from_trimesh(geometry, smooth=False), pose=self.transform @ node_transform)
        else:
            scene.add(pyrender.Mesh.from_trimesh(loaded, smooth=False), pose=self.transform)
        camera = pyrender.PerspectiveCamera(yfov=self.fov, aspectRatio=1.0, znear=0.05, zfar=200.0)
        self._camera_node = scene.add(camera, pose=np.eye(4))
        self._scene = scene
        try:
            self._renderer = pyrender.OffscreenRenderer(self.resolution, self.resolution)
        except Exception as err:
            raise RenderError(f"cannot create a {self.backend} rendering context: {err}") from None
        self._flags = pyrender.RenderFlags.FLAT

    def render(self, x: float, y: float, theta: float, floor_height: float = 0.0) -> np.ndarray:
        """(H, W, 3) uint8 view from (x, y) metres at heading ``theta`` radians, camera at
        ``floor_height + camera_height``."""
        if self._renderer is None:
            self._open()
        pose = camera_pose(x, y, floor_height + self.camera_height, theta)
        self._scene.set_pose(self._camera_node, pose)
        color, _ = self._renderer.render(self._scene, flags=self._flags)
        return np.ascontiguousarray(color[:, :, :3], dtype=np.uint8)

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.delete()
            self._renderer = None
        self._scene = None

    def __enter__(self) -> "Renderer":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __del__(self):  # pragma: no cover - best effort at interpreter exit
        try:
            self.close()
        except Exception:
            pass
