"""The region graph as the navigator reads it: regions, the doors between them, their lengths.

The data classes and the versioned JSON file; :func:`distnav.world.graph.build_graph` builds one from a
world's lattice (see its module for what a door, a target pose and the lengths are). Plain numpy: the
training stack and the robot-side runtime read the same file with the same code.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

import numpy as np

from distnav_runtime.errors import ConfigError

GRAPH_FORMAT = "distnav-region-graph"
GRAPH_VERSION = 1
"""Version of the JSON layout written by :meth:`RegionGraph.to_json`."""


@dataclass
class Door:
    """An edge of the region graph: where two regions meet (see the module docstring)."""

    id: int
    regions: tuple[int, int]
    """The two region indices, smaller first."""
    cells: tuple[np.ndarray, np.ndarray]
    """Boundary cell indices in ``regions[0]`` and in ``regions[1]``."""
    centre: tuple[float, float]
    """(x, y) metres: the mean position of all its boundary cells."""
    kind: str
    """'door' or 'opening' where the task's layout declares it, else 'passage' (a user's mesh)."""
    targets: tuple[tuple[float, float, float], tuple[float, float, float]]
    """(x, y, θ) metres/radians a head is told to cross it: ``targets[i]`` leads out of ``regions[i]``."""

    def side(self, region: int) -> int:
        """0 or 1: which of the door's regions ``region`` is."""
        if region not in self.regions:
            raise ValueError(f"door {self.id} does not touch region {region}")
        return self.regions.index(region)

    def other(self, region: int) -> int:
        """The region across the door from ``region``."""
        return self.regions[1 - self.side(region)]

    def far_cells(self, region: int) -> np.ndarray:
        """The cells reached by crossing the door out of ``region``."""
        return self.cells[1 - self.side(region)]

    def target(self, region: int) -> tuple[float, float, float]:
        """The target pose of crossing the door out of ``region``."""
        return self.targets[self.side(region)]


@dataclass
class RegionNode:
    """A node of the region graph."""

    name: str
    kind: str
    """'room', 'corridor', 'hall' where the task's layout says, else 'region'."""
    outline: list[tuple[float, float]]
    """Corners of the region's box or polygon, metres."""
    cells: int
    """Traversable cells."""
    doors: list[int]
    """Ids of its doors, in id order."""
    centre: tuple[float, float, float]
    """(x, y, θ): the region's cell nearest to the mean of its cells (θ 0) — a room goal's pose."""


class RegionGraph:
    """Regions, doors and lengths of one world (:func:`build_graph`)."""

    def __init__(self, task_name: str, regions: list[RegionNode], doors: list[Door], lengths: list[np.ndarray],
                 from_inside: list[np.ndarray], step: float):
        self.task_name = task_name
        self.regions = regions
        self.doors = doors
        self.lengths = lengths
        """lengths[r]: (D_r, D_r) int, D_r = len(regions[r].doors), in the order of regions[r].doors."""
        self.from_inside = from_inside
        """from_inside[r]: (D_r,) float, mean actions from r's poses to crossing each of its doors."""
        self.step = step

    @property
    def region_names(self) -> list[str]:
        return [r.name for r in self.regions]

    def region_index(self, name: str) -> int:
        names = self.region_names
        if name not in names:
            raise ConfigError(f"{self.task_name}: no region named '{name}' (regions: {', '.join(names)})")
        return names.index(name)

    def neighbours(self, region: int) -> list[int]:
        """Regions one door away, in door order, each once."""
        seen: list[int] = []
        for d in self.regions[region].doors:
            other = self.doors[d].other(region)
            if other not in seen:
                seen.append(other)
        return seen

    def length(self, region: int, entry_door: int, exit_door: int) -> int:
        """Actions inside ``region`` from entering through ``entry_door`` to crossing ``exit_door`` (−1: no way)."""
        doors = self.regions[region].doors
        return int(self.lengths[region][doors.index(entry_door), doors.index(exit_door)])

    def inside_length(self, region: int, exit_door: int) -> float:
        """Mean actions from anywhere in ``region`` to crossing ``exit_door``."""
        return float(self.from_inside[region][self.regions[region].doors.index(exit_door)])

    def edges(self) -> set[frozenset[str]]:
        """The pairs of region names joined by at least one door."""
        return {frozenset(self.region_names[k] for k in d.regions) for d in self.doors}

    # ---------------------------------------------------------------------------------------- the file
    def to_json(self) -> dict:
        """The graph as JSON-ready data (format and version first)."""
        names = self.region_names

        def xy(p) -> list[float]:
            return [round(float(v), 4) for v in p]

        regions = []
        for r, node in enumerate(self.regions):
            regions.append({
                "name": node.name, "kind": node.kind, "cells": node.cells, "outline": [xy(c) for c in node.outline],
                "centre": xy(node.centre), "neighbours": [names[k] for k in self.neighbours(r)], "doors": node.doors,
                "lengths": self.lengths[r].astype(int).tolist(),
                "from_inside": [round(float(v), 2) for v in self.from_inside[r]],
            })
        doors = [{"id": d.id, "regions": [names[k] for k in d.regions], "kind": d.kind, "centre": xy(d.centre),
                  "cells": [d.cells[0].astype(int).tolist(), d.cells[1].astype(int).tolist()],
                  "targets": [xy(t) for t in d.targets]} for d in self.doors]
        return {"format": GRAPH_FORMAT, "version": GRAPH_VERSION, "task": self.task_name, "step": self.step,
                "regions": regions, "doors": doors,
                "notes": "lengths[i][j]: actions inside the region from entering by its i-th door to crossing its "
                         "j-th (the order of 'doors'), -1 if none; from_inside: mean actions from its poses to "
                         "crossing each door; a door's cells: its boundary cells in each of its regions; "
                         "targets[i]: the pose (x, y, theta rad) a head is told to cross it out of regions[i]"}

    @classmethod
    def from_json(cls, data: dict, where: str = "region graph") -> "RegionGraph":
        """Read :meth:`to_json`'s data; another format or version is one clear error."""
        if not isinstance(data, dict) or data.get("format") != GRAPH_FORMAT:
            raise ConfigError(f"{where}: not a distnav region graph (format {data.get('format')!r})"
                              if isinstance(data, dict) else f"{where}: not a distnav region graph")
        if data.get("version") != GRAPH_VERSION:
            raise ConfigError(f"{where}: region graph version {data.get('version')}, this distnav reads "
                              f"version {GRAPH_VERSION}: build it again (`distnav scene graph`)")
        names = [r["name"] for r in data["regions"]]
        doors = [Door(d["id"], (names.index(d["regions"][0]), names.index(d["regions"][1])),
                      (np.asarray(d["cells"][0], dtype=np.int64), np.asarray(d["cells"][1], dtype=np.int64)),
                      tuple(d["centre"]), d["kind"], (tuple(d["targets"][0]), tuple(d["targets"][1])))
                 for d in data["doors"]]
        regions = [RegionNode(r["name"], r["kind"], [tuple(c) for c in r["outline"]], r["cells"], list(r["doors"]),
                              tuple(r["centre"])) for r in data["regions"]]
        lengths = [np.asarray(r["lengths"], dtype=np.int64).reshape(len(r["doors"]), len(r["doors"]))
                   for r in data["regions"]]
        inside = [np.asarray(r["from_inside"], dtype=np.float64) for r in data["regions"]]
        return cls(data["task"], regions, doors, lengths, inside, float(data["step"]))

    @classmethod
    def read(cls, path) -> "RegionGraph":
        try:
            data = json.loads(open(path).read())
        except (OSError, json.JSONDecodeError) as err:
            raise ConfigError(f"{path}: cannot read the region graph ({err})") from None
        return cls.from_json(data, str(path))
