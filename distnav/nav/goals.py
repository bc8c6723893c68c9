"""Any-goal navigation on the world: :class:`GoalResolver` resolves a goal with the world's lattice (a pose
goal's cell, region and the actions from each door of its region to it). The plan state per robot
(:class:`GoalPlanner`, :class:`Goal`) is :mod:`distnav_runtime.goals`, shared with the robot-side runtime.

A goal is a region name or a position (x, y) metres (a θ after them is ignored here; the env judges the
heading, where a goal asks for one); positions are looked up on the world's lattice, so a goal in a wall
or off the floor is one clear error.
"""

from __future__ import annotations

import numpy as np

from distnav.world.graph import RegionGraph
from distnav.world.grid import bfs_from_sources
from distnav_runtime.goals import Goal, GoalPlanner, Resolver  # noqa: F401 (re-exported)


class GoalResolver(Resolver):
    """Position goals on one world's lattice: the goal's cell (a goal in a wall is one ConfigError naming it),
    its region, and the actions inside that region from each of its doors to the cell."""

    def __init__(self, graph: RegionGraph, world):
        super().__init__(graph)
        self.world = world
        self._from_doors: dict[tuple[int, int], np.ndarray] = {}

    def position_goal(self, xy: np.ndarray) -> Goal:
        cell = self.world.goal_cell_of(xy)
        k = int(self.world.cell_region[cell])
        return self.cell_goal(k, self.world.grid.positions[cell], self.door_costs(cell))

    def from_door(self, region: int, door: int) -> np.ndarray:
        """(num_poses,) int32: fewest actions inside ``region`` from its side of ``door`` (any heading) to each
        pose; −1 outside the region or out of reach. One BFS a door side, kept: every cell's costs read it."""
        key = (int(region), int(door))
        if key not in self._from_doors:
            world, h = self.world, self.world.grid.num_headings
            entry = self.graph.doors[door].cells[self.graph.doors[door].side(region)]
            inside = np.repeat(world.cell_region == region, h)
            sources = (np.asarray(entry, dtype=np.int64)[:, None] * h + np.arange(h)[None]).ravel()
            self._from_doors[key] = bfs_from_sources(world.grid.next_pose, sources[inside[sources]], inside)
        return self._from_doors[key]

    def door_costs(self, cell: int) -> dict[int, float]:
        """{door id: fewest actions inside the cell's region from the region's side of the door to the cell}."""
        k = int(self.world.cell_region[cell])
        h = self.world.grid.num_headings
        costs = {}
        for d in self.graph.regions[k].doors:
            reach = self.from_door(k, d)[cell * h + np.arange(h)]
            reach = reach[reach >= 0]
            if len(reach):
                costs[d] = float(reach.min())
        return costs
