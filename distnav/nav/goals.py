"""Any-goal navigation, the navigator's side: from each robot's goal and the region it acts in, the goal
input its region head is told (a run trained with ``--goals any``).

* In the goal's region the head is told the goal: a pose goal's (x, y) with θ 0 (the heads learnt cells
  inside their region that way), a room goal's centre cell.
* Elsewhere it is told the next door on the plan (:mod:`distnav.nav.plan`): the door's target pose, the
  far side of the door facing the crossing direction, as the heads learnt their doors in training.

A goal is a region name or a position (x, y) metres (a θ after them is ignored here; the env judges the
heading, where a goal asks for one); positions are looked up on the world's lattice, so a goal in a wall
or off the floor is one clear error. The goal of every robot can change between steps (evaluation passes
each trial's goal with its observation): a new goal starts a new plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from distnav.errors import ConfigError
from distnav.nav.plan import Plan, Replanner
from distnav.world.graph import RegionGraph


@dataclass(frozen=True)
class Goal:
    """A goal resolved on the world: its region, what its region's head is told, the plan's last costs."""

    region: int
    head_goal: tuple[float, float, float]
    """(x, y, θ) the goal region's head is told."""
    costs: dict[int, float] | None
    """Actions from each door of the goal region to the goal (None: a room goal, reached on entering)."""
    name: str


class GoalResolver:
    """Goals (region names or positions) → :class:`Goal`, on one world (kept, as evaluation asks again)."""

    def __init__(self, graph: RegionGraph, world):
        self.graph, self.world = graph, world
        self._kept: dict = {}

    def resolve(self, goal) -> Goal:
        key = goal if isinstance(goal, str) else tuple(np.round(np.asarray(goal, dtype=np.float64)[:2], 4))
        if key not in self._kept:
            self._kept[key] = self._resolve(goal)
        return self._kept[key]

    def _resolve(self, goal) -> Goal:
        graph, world = self.graph, self.world
        if isinstance(goal, str):
            k = graph.region_index(goal)
            return Goal(k, tuple(graph.regions[k].centre), None, goal)
        values = np.asarray(goal, dtype=np.float64).ravel()
        if len(values) < 2 or not np.isfinite(values[:2]).all():
            raise ConfigError(f"goal: expected a region name or (x, y[, θ]), got {goal!r}")
        cell = world.goal_cell_of(values[:2])
        k = int(world.cell_region[cell])
        h = world.grid.num_headings
        inside = np.repeat(world.cell_region == k, h)
        dist = world.grid.distances_to(cell * h + np.arange(h), inside)
        costs = {}
        for d in graph.regions[k].doors:
            door = graph.doors[d]
            entry = door.cells[door.side(k)]
            reach = dist[(entry[:, None] * h + np.arange(h)[None]).ravel()]
            reach = reach[reach >= 0]
            if len(reach):
                costs[d] = float(reach.min())
        x, y = world.grid.positions[cell]
        return Goal(k, (float(x), float(y), 0.0), costs, f"({x:g}, {y:g})")


class GoalPlanner:
    """Per robot of a batch: its goal, its plan, the goal input of the head acting now (see the module)."""

    def __init__(self, graph: RegionGraph, world):
        self.graph = graph
        self.resolver = GoalResolver(graph, world)
        self.reset(1)

    def reset(self, batch: int, goal=None) -> None:
        """New episodes; ``goal`` (a region name or (x, y[, θ])) for all of them, or None: the goal each
        step's observation gives."""
        self.fixed = None if goal is None else self.resolver.resolve(goal)
        self.goals: list[Goal | None] = [self.fixed] * batch
        self.keys: list = [None] * batch
        self.replanners: list[Replanner | None] = [None] * batch
        self.doors = np.full(batch, -1, dtype=np.int64)
        """(B,) the door each robot's head was last told to cross (−1: the goal itself)."""

    def plan_of(self, row: int) -> Plan | None:
        replanner = self.replanners[row]
        return None if replanner is None else replanner.plan

    def goal_of(self, row: int) -> Goal | None:
        return self.goals[row]

    def head_goals(self, rows: np.ndarray, goals: np.ndarray, regions: list[str]) -> np.ndarray:
        """(n, 3) float32 goal inputs for robots ``rows`` acting in ``regions`` (names) with observed ``goals``
        (n, 3) (ignored where :meth:`reset` fixed the goal)."""
        out = np.zeros((len(rows), 3), dtype=np.float32)
        for i, (row, region_name) in enumerate(zip(rows, regions)):
            if self.fixed is None:
                key = tuple(np.round(np.asarray(goals[i], dtype=np.float64)[:2], 4))
                if key != self.keys[row]:
                    self.keys[row] = key
                    self.goals[row] = self.resolver.resolve(goals[i])
                    self.replanners[row] = None
            goal = self.goals[row]
            if self.replanners[row] is None:
                self.replanners[row] = Replanner(self.graph, goal.region, goal.costs)
            here = self.graph.region_index(region_name)
            door = self.replanners[row].update(here)
            self.doors[row] = -1 if door is None else door
            out[i] = goal.head_goal if door is None else self.graph.doors[door].target(here)
        return out
