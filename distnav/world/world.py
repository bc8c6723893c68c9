"""A task's world: scene mesh, traversable grid, regions, exits, distances and observation cache.

Everything derived from a task is stored in a folder under the distnav cache
(``$DISTNAV_CACHE``, default ``~/.cache/distnav``), named after the task and a hash of everything
the geometry depends on, so it is computed once and reused until the task changes:

* ``scene.glb``/``scene.obj`` — the generated mesh (procedural tasks only);
* ``grid.npz`` — the lattice and pose graph (:mod:`distnav.world.grid`);
* ``obs-<res>-<backend>-<hash>.h5`` — the observation cache (:mod:`distnav.world.cache`);
* ``views-<res>-<backend>-<hash>.h5`` — the denser views of continuous motion (:mod:`distnav.world.views`),
  built only when asked for (``views="dense"``).
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import zipfile
from functools import cached_property, partial
from pathlib import Path
from typing import Any

import numpy as np

from distnav.config import RegionConfig, TaskConfig, load_task, stable_hash, to_dict
from distnav.errors import ConfigError
from distnav.world import cache as obs_cache
from distnav.world.graph import Door, RegionGraph, build_graph
from distnav.world.grid import FORWARD, GRID_VERSION, RASTER_RES, Grid, build_grid
from distnav.world.regions import label_cells, region_exits
from distnav.world.render import RENDER_VERSION, Renderer, select_backend
from distnav.io import atomic_write
from distnav.world.scene import SceneSource, detect_floor_height, load_geometry, scene_source
from distnav.world.views import ViewGrid


CELL_DISTANCES_KEPT = 256
"""Distance arrays to single cells a world keeps (:meth:`World.cell_distances`; ~40 KB each on Task 3)."""


def cache_root() -> Path:
    """Folder for derived world data: ``$DISTNAV_CACHE`` or ``~/.cache/distnav``."""
    return Path(os.environ.get("DISTNAV_CACHE", Path.home() / ".cache" / "distnav")).expanduser()


def _fmt_pose(p) -> str:
    return "[" + ", ".join(f"{v:g}" for v in p) + "]"


class World:
    """The derived, static world of one task. Build with :meth:`World.load`."""

    def __init__(self, task: TaskConfig, folder: Path, source: SceneSource, grid: Grid):
        self.task = task
        self.folder = folder
        self.source = source
        self.grid = grid
        where = f"{task.source or task.name}: "
        self.region_names = task.region_names
        self.start_pose = self._start_pose(where)
        self.goal_cell = self._goal_cell(where)
        self.cell_region = label_cells(grid.positions, task.regions, where)
        fwd = grid.forward_cell_neighbours()
        self.exit_cells, self.next_region = region_exits(self.cell_region, fwd, self.goal_cell, len(task.regions))
        self.play_regions = np.arange(len(task.regions))
        """Indices of the regions a whole-task episode plays in (random starts are drawn there)."""
        if task.route_regions is not None:
            self._shorten_route(task.route_regions, where)

    # ----------------------------------------------------------------------------------------
    @classmethod
    def load(cls, task: TaskConfig | str | int | Path, **agent_overrides) -> "World":
        """Load (or compute and store) the world of ``task``. Overrides replace agent fields."""
        task = load_task(task, **agent_overrides)
        agent = task.agent
        if task.scene.layout is not None:
            source = None  # generated into the world folder below
            scene_key: dict[str, Any]  # (the other branch's holds numbers)
            scene_key = {"layout": task.scene.layout, "keep_free": [list(task.start[:2]), list(task.goal[:2])]}
        else:
            source = scene_source(task)  # hashes the user's mesh (and its .mtl files) once
            scene_key = {"mesh_sha256": source.sha256, "up": task.scene.up_axis, "scale": task.scene.scale}
        geometry_key = {
            "scene": scene_key,
            "floor_height": task.scene.floor_height,
            "agent": [agent.radius, agent.height, agent.step, agent.turn_deg],
            "start": list(task.start[:2]),
            "grid_version": GRID_VERSION,
        }
        folder = cache_root() / f"{task.name}-{stable_hash(geometry_key)}"
        folder.mkdir(parents=True, exist_ok=True)
        if source is None:
            source = scene_source(task, folder)
        grid_path = folder / "grid.npz"
        grid = None
        if grid_path.is_file():
            try:
                with np.load(grid_path) as arrays:
                    grid = Grid.from_arrays(arrays)
            except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
                grid = None  # a corrupt file, or one of an older layout (a key missing): recomputed
        if grid is None:
            mesh = load_geometry(source)
            floor = task.scene.floor_height
            if floor is None:
                # The generator puts the floor at z = 0; a user's mesh has its floor detected.
                floor = 0.0 if task.scene.layout is not None else detect_floor_height(mesh)
            grid = build_grid(mesh, task.start[:2], agent.step, agent.radius, agent.height, agent.num_headings, floor)
            # ignore: mypy matches **arrays against savez's allow_pickle: bool (no key is called that)
            atomic_write(grid_path, lambda tmp: np.savez(open(tmp, "wb"), **grid.to_arrays()))  # type: ignore[arg-type]
        if task.auto_regions:  # regions: auto — segment the geometry, on a world with one region over everything
            from distnav.world.segment import auto_regions

            everything = RegionConfig("everything", box=(-1e9, -1e9, 1e9, 1e9))
            whole = cls(dataclasses.replace(task, regions=[everything], auto_regions=False), folder, source, grid)
            task = dataclasses.replace(task, regions=auto_regions(whole).regions, auto_regions=False)
        return cls(task, folder, source, grid)

    def _start_pose(self, where: str) -> int:
        origin_cell = self.grid.cell_index().get((0, 0))
        if origin_cell is None:
            raise ConfigError(
                f"{where}start: {_fmt_pose(self.task.start)} is not traversable (inside an obstacle, off the floor, "
                f"or closer than the agent's radius {self.task.agent.radius} m to geometry)"
            )
        heading = self.grid.nearest_heading(np.deg2rad(self.task.start[2]))
        return origin_cell * self.grid.num_headings + heading

    def _goal_cell(self, where: str) -> int:
        grid = self.grid
        goal_xy = np.asarray(self.task.goal[:2], dtype=np.float64)
        ij = np.round((goal_xy - grid.origin) / grid.step).astype(int)
        cell = grid.cell_index().get((int(ij[0]), int(ij[1])))
        if cell is None:
            lattice_xy = grid.origin + ij * grid.step
            if grid.point_is_free(lattice_xy):
                raise ConfigError(f"{where}goal: {_fmt_pose(self.task.goal)} is not reachable from the start")
            raise ConfigError(
                f"{where}goal: {_fmt_pose(self.task.goal)} is inside an obstacle or off the floor "
                f"(nearest lattice point {_fmt_pose(lattice_xy)})"
            )
        if cell == self.start_pose // grid.num_headings:
            raise ConfigError(f"{where}goal: {_fmt_pose(self.task.goal)} is the start cell")
        return cell

    # ----------------------------------------------------------------------------------------
    @property
    def num_poses(self) -> int:
        return self.grid.num_poses

    @cached_property
    def pose_region(self) -> np.ndarray:
        """(N,) int32 region index of every pose."""
        return np.repeat(self.cell_region, self.grid.num_headings)

    @cached_property
    def poses_xyt(self) -> np.ndarray:
        """(N, 3) float64 (x, y, θ) of every pose, metres and radians."""
        return self.grid.pose_xyt(np.arange(self.num_poses))

    @cached_property
    def goal_poses(self) -> np.ndarray:
        """Poses that count as reaching the goal (every heading, or the goal heading only)."""
        h = self.grid.num_headings
        if self.task.goal_heading:
            return np.array([self.goal_cell * h + self.grid.nearest_heading(np.deg2rad(self.task.goal[2]))])
        return self.goal_cell * h + np.arange(h)

    @cached_property
    def goal_xyt(self) -> np.ndarray:
        """(3,) float32 global goal (x, y, θ) in metres/radians, θ from the task (snapped cell)."""
        xy = self.grid.positions[self.goal_cell]
        return np.array([xy[0], xy[1], np.deg2rad(self.task.goal[2]) % (2 * np.pi)], dtype=np.float32)

    def region_index(self, name: str) -> int:
        if name not in self.region_names:
            raise ConfigError(
                f"{self.task.source or self.task.name}: no region named '{name}' (regions: {', '.join(self.region_names)})"
            )
        return self.region_names.index(name)

    def target_poses(self, region: str | None = None, past_exit: bool = False) -> np.ndarray:
        """Poses that end an episode successfully: the goal, or a region's exit cells (``past_exit``: the
        cells of the next region one forward move past them, so that the step across is part of the region)."""
        if region is None:
            return self.goal_poses
        k = self.region_index(region)
        if self.next_region[k] < 0:
            return self.goal_poses
        h = self.grid.num_headings
        cells = np.unique(self._past_exit_poses(k) // h) if past_exit else self.exit_cells[k]
        return (cells[:, None] * h + np.arange(h)[None]).ravel()

    def _past_exit_poses(self, k: int) -> np.ndarray:
        """The poses one forward move past region ``k``'s exit cells that lie in its next region."""
        ahead = self.grid.next_pose[self.target_poses(self.region_names[k]), FORWARD]
        ahead = ahead[ahead >= 0]
        return ahead[self.pose_region[ahead] == self.next_region[k]]

    def entry_poses(self, region: str | None = None) -> np.ndarray:
        """Poses where a route to the goal enters ``region``: the task's start if it lies there, and the poses
        one forward move past the exit of every region whose next region this is (None: the task's start)."""
        if region is None:
            return np.array([self.start_pose])
        k = self.region_index(region)
        poses = [self.start_pose] if self.pose_region[self.start_pose] == k else []
        for j, nxt in enumerate(self.next_region):
            if nxt == k:
                poses.extend(self._past_exit_poses(j).tolist())
        return np.unique(np.array(poses, dtype=np.int64))

    def distances(self, region: str | None = None, past_exit: bool = False) -> np.ndarray:
        """(N,) int32 fewest actions from each pose to the target of ``region`` (None: the goal); see
        :meth:`target_poses` for ``past_exit``."""
        key = (region or "", bool(past_exit) and region is not None)
        store = self.__dict__.setdefault("_distances", {})
        if key not in store:
            store[key] = self.grid.distances_to(self.target_poses(region, past_exit))
        return store[key]

    # ---------------------------------------------------------------------------------------- any goal
    @cached_property
    def graph(self) -> RegionGraph:
        """The region graph: regions, the doors between them, lengths (:mod:`distnav.world.graph`)."""
        return build_graph(self)

    def region_poses(self, region: int) -> np.ndarray:
        """Pose indices of region ``region`` (an index)."""
        return np.flatnonzero(self.pose_region == region)

    def door_targets(self, door: Door, region: int, past_exit: bool) -> np.ndarray:
        """Poses that count as leaving ``region`` by ``door``: its far-side cells (``past_exit``) or its cells in
        the region (the region's last cells before it), every heading."""
        cells = door.far_cells(region) if past_exit else door.cells[door.side(region)]
        h = self.grid.num_headings
        return (cells[:, None] * h + np.arange(h)[None]).ravel()

    def door_distances(self, door: Door, region: int, past_exit: bool) -> np.ndarray:
        """(N,) int32 actions from every pose to :meth:`door_targets` (kept: a door is asked for often)."""
        key = ("door", door.id, region, bool(past_exit))
        store = self.__dict__.setdefault("_distances", {})
        if key not in store:
            store[key] = self.grid.distances_to(self.door_targets(door, region, past_exit))
        return store[key]

    def door_entry_poses(self, region: int, door: int | None = None) -> np.ndarray:
        """Poses one forward move into ``region`` from the far side of any of its doors (``door``: of that door
        alone): where a route through a door enters it (a region episode's entry starts when any goal is trained)."""
        h = self.grid.num_headings
        poses = []
        for d in self.graph.regions[region].doors if door is None else [door]:
            doorway = self.graph.doors[d]
            outside = doorway.far_cells(region)
            ahead = self.grid.next_pose[(outside[:, None] * h + np.arange(h)[None]).ravel(), FORWARD]
            poses.extend(ahead[(ahead >= 0) & (self.pose_region[np.maximum(ahead, 0)] == region)].tolist())
        return np.unique(np.array(poses, dtype=np.int64))

    def cell_distances(self, cell: int) -> np.ndarray:
        """(N,) int32 actions from every pose to cell ``cell`` (any heading); the last few asked are kept."""
        store = self.__dict__.setdefault("_cell_distances", {})
        if cell in store:
            store[cell] = store.pop(cell)  # most recent last
        else:
            h = self.grid.num_headings
            store[cell] = self.grid.distances_to(cell * h + np.arange(h))
            while len(store) > CELL_DISTANCES_KEPT:
                store.pop(next(iter(store)))
        return store[cell]

    def goal_cell_of(self, xy, where: str = "goal") -> int:
        """The traversable cell a goal position (x, y) metres names: the lattice cell within half a step of it.
        A goal in a wall, off the floor or on a cell the start cannot reach is one ConfigError naming it."""
        x, y = float(xy[0]), float(xy[1])
        cell, d = self.grid.nearest_cell((x, y))
        if d > self.grid.step / 2 + 1e-6:
            free = bool(self.grid.point_is_free(np.array([x, y])))
            why = "not reachable from the start" if free else "inside an obstacle or off the floor"
            raise ConfigError(f"{self.task.source or self.task.name}: {where} ({x:g}, {y:g}) is {why} (the nearest "
                              f"traversable cell is {d:.2f} m away, at {_fmt_pose(self.grid.positions[cell])})")
        return cell

    def _shorten_route(self, k: int, where: str) -> None:
        """``route_regions: k``: start where the route enters its k-th region from the goal; play in the last k."""
        route = self.route_regions
        if k > len(route):
            raise ConfigError(f"{where}route_regions: {k} is more than the {len(route)} regions the route crosses "
                              f"({', '.join(route)})")
        keep = [self.region_index(name) for name in route[-k:]]
        self.start_pose = int(next(p for p in self.shortest_route() if self.pose_region[p] == keep[0]))
        self.play_regions = np.array(keep)

    def shortest_route(self, start_pose: int | None = None, distances: np.ndarray | None = None) -> np.ndarray:
        """Pose indices along one shortest path from ``start_pose`` (default: the task's start) down ``distances``
        (default: to the goal; :meth:`distances` or :meth:`cell_distances` for another target) to 0."""
        pose = self.start_pose if start_pose is None else int(start_pose)
        dist = self.distances(None) if distances is None else distances
        route = [pose]
        while dist[pose] > 0:
            nxt = self.grid.next_pose[pose]
            pose = int(min((p for p in nxt if p >= 0 and dist[p] == dist[pose] - 1), key=lambda p: p))
            route.append(pose)
        return np.array(route)

    @property
    def route_regions(self) -> list[str]:
        """Region names along the shortest route, in order."""
        names: list[str] = []
        for pose in self.shortest_route():
            name = self.region_names[self.pose_region[pose]]
            if not names or names[-1] != name:
                names.append(name)
        return names

    # ----------------------------------------------------------------------------------------
    def cache_hash(self, backend: str) -> str:
        a = self.task.agent
        camera = {"camera_height": a.camera_height, "fov_deg": a.fov_deg, "resolution": a.resolution}
        return stable_hash(
            self.source.sha256, self.grid.floor_height, self.grid.num_poses, self.folder.name, camera, backend,
            RENDER_VERSION,
        )

    def cache_path(self, backend: str) -> Path:
        return self.folder / f"obs-{self.task.agent.resolution}-{backend}-{self.cache_hash(backend)}.h5"

    def ensure_cache(
        self, backend: str = "auto", jobs: int | None = None, progress: bool = True, in_process: bool | None = None
    ) -> Path:
        """Build the observation cache unless a valid one exists; return its path.

        jobs: rendering processes (None: one a core, fewer for a small scene; distnav.world.cache.default_jobs).
        in_process=None renders in this process only where it cannot start children (a daemon).
        """
        backend = select_backend(backend)
        path = self.cache_path(backend)
        expected = self.cache_hash(backend)
        if obs_cache.is_valid_cache(path, expected):
            return path
        if in_process is None:
            import multiprocessing

            in_process = bool(multiprocessing.current_process().daemon)
        arrays = {
            "poses": self.poses_xyt.astype(np.float32),
            "cells": (np.arange(self.num_poses) // self.grid.num_headings).astype(np.int32),
            "next_pose": self.grid.next_pose,
            "regions": self.pose_region.astype(np.int32),
        }
        return self._build_cache(path, expected, backend, arrays, self.poses_xyt, self.pose_region, jobs, in_process,
                                 progress)

    def _build_cache(self, path: Path, expected: str, backend: str, arrays: dict, poses_xyt: np.ndarray,
                     pose_regions: np.ndarray, jobs: int | None, in_process: bool, progress: bool) -> Path:
        """Render ``poses_xyt`` into the cache file ``path`` (distnav.world.cache), its attributes this world's."""
        a = self.task.agent
        attrs = {
            "format": obs_cache.CACHE_FORMAT,
            "hash": expected,
            "mesh_sha256": self.source.sha256,
            "agent": json.dumps(to_dict(a)),
            "backend": backend,
            "resolution": a.resolution,
            "region_names": json.dumps(self.region_names),
            "task": self.task.name,
        }
        template = {
            "mesh_path": str(self.source.path),
            "transform": self.source.transform,
            "camera_height": a.camera_height,
            "fov_deg": a.fov_deg,
            "resolution": a.resolution,
            "backend": backend,
            "floor_height": self.grid.floor_height,
        }
        return obs_cache.build_cache(
            path, attrs, arrays, template, poses_xyt, pose_regions, jobs=jobs, in_process=in_process,
            progress=progress,
        )

    def open_cache(self, backend: str = "auto") -> obs_cache.ObservationCache:
        backend = select_backend(backend)
        return obs_cache.ObservationCache(self.cache_path(backend), self.cache_hash(backend))

    # ---------------------------------------------------------------------------------- denser views
    @cached_property
    def view_grid(self) -> ViewGrid:
        """The finer poses continuous motion sees with ``views="dense"`` (:mod:`distnav.world.views`)."""
        return ViewGrid.of(self.grid)

    def views_hash(self, backend: str) -> str:
        v = self.view_grid
        return stable_hash(self.cache_hash(backend), "views", v.spacing, v.headings, len(v.points))

    def views_path(self, backend: str) -> Path:
        return self.folder / f"views-{self.task.agent.resolution}-{backend}-{self.views_hash(backend)}.h5"

    def ensure_views(self, backend: str = "auto", jobs: int | None = None, progress: bool = True,
                     in_process: bool | None = None) -> Path:
        """Build the denser views' cache (:attr:`view_grid`) unless a valid one exists; return its path.
        ``jobs``: rendering processes (None: one a core); ``in_process`` as :meth:`ensure_cache`."""
        backend = select_backend(backend)
        path, expected = self.views_path(backend), self.views_hash(backend)
        if obs_cache.is_valid_cache(path, expected):
            return path
        if in_process is None:
            import multiprocessing

            in_process = bool(multiprocessing.current_process().daemon)
        v = self.view_grid
        poses = v.poses_xyt()
        regions = np.repeat(self.cell_region[self.nearest_cells(v.points)], v.headings).astype(np.int32)
        arrays = {"poses": poses.astype(np.float32), "regions": regions}
        return self._build_cache(path, expected, backend, arrays, poses, regions, jobs,
                                 in_process, progress)

    def nearest_cells(self, xy: np.ndarray, chunk: int = 2048) -> np.ndarray:
        """(n,) the lattice cell nearest to each of the (n, 2) positions ``xy``, metres."""
        positions = self.grid.positions
        out = np.empty(len(xy), dtype=np.int64)
        for first in range(0, len(xy), chunk):
            block = np.asarray(xy[first:first + chunk], dtype=np.float64)
            out[first:first + chunk] = np.argmin(((block[:, None, :] - positions[None]) ** 2).sum(axis=2), axis=1)
        return out

    def open_views(self, backend: str = "auto") -> obs_cache.ObservationCache:
        backend = select_backend(backend)
        return obs_cache.ObservationCache(self.views_path(backend), self.views_hash(backend))

    def renderer(self, backend: str = "auto") -> Renderer:
        """A renderer of this world's camera (GL context created on first use, in the caller's process)."""
        a = self.task.agent
        return Renderer(self.source.path, self.source.transform, a.camera_height, a.fov_deg, a.resolution, backend)

    def render_pose(self, renderer: Renderer, x: float, y: float, theta: float) -> np.ndarray:
        return renderer.render(x, y, theta, self.grid.floor_height)

    def export(self, out: Path) -> dict[str, Path]:
        """Copy the scene files into ``out`` (for `distnav scene build --out`)."""
        out = Path(out)
        out.mkdir(parents=True, exist_ok=True)
        written = {}
        for name in ("scene.glb", "scene.obj", "grid.npz"):
            src = self.folder / name
            if src.is_file():
                dst = out / name
                atomic_write(dst, partial(shutil.copyfile, src))
                written[name] = dst
        return written

    def summary(self) -> dict:
        """Cells per region, route length and exits, for `distnav scene info`."""
        grid = self.grid
        route = self.shortest_route()
        per_region = {name: int((self.cell_region == k).sum()) for k, name in enumerate(self.region_names)}
        return {
            "task": self.task.name,
            "folder": str(self.folder),
            "mesh": str(self.source.path),
            "floor_height": round(grid.floor_height, 3),
            "cells": grid.num_cells,
            "poses": grid.num_poses,
            "free_floor_m2": round(float((grid.floor & (grid.clearance > 0)).sum()) * RASTER_RES**2, 1),
            "traversable_area_m2": round(grid.num_cells * grid.step**2, 2),
            "cells_per_region": per_region,
            "exit_cells": {n: int(len(e)) for n, e in zip(self.region_names, self.exit_cells)},
            "next_region": {
                n: (self.region_names[k] if k >= 0 else "goal") for n, k in zip(self.region_names, self.next_region)
            },
            "route_actions": int(len(route) - 1),
            "route_regions": self.route_regions,
        }
