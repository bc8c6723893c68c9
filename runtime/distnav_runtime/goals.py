"""Any-goal navigation's plan state per robot: from each robot's goal and the region it acts in, the goal
input its region head is told (a run trained with ``--goals any``).

* In the goal's region the head is told the goal: a pose goal's (x, y) with θ 0 (the heads learnt cells
  inside their region that way), a room goal's centre cell.
* Elsewhere it is told the next door on the plan (:mod:`distnav_runtime.plan`): the door's target pose, the
  far side of the door facing the crossing direction, as the heads learnt their doors in training.

A goal is resolved into a :class:`Goal` by a resolver (distnav.nav.goals.GoalResolver on the world in the
training stack, :class:`TableResolver` on the bundle's tables on a robot). The goal of every robot can
change between steps (evaluation passes each trial's goal with its observation): a new goal starts a new plan.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from distnav_runtime.errors import ConfigError
from distnav_runtime.graph import RegionGraph
from distnav_runtime.plan import Plan, Replanner


def goal_key(goal):
    """What identifies a goal: a region name, or its (x, y) rounded to 0.1 mm."""
    return goal if isinstance(goal, str) else tuple(np.round(np.asarray(goal, dtype=np.float64)[:2], 4))


@dataclass(frozen=True)
class Goal:
    """A goal resolved on the world: its region, what its region's head is told, the plan's last costs."""

    region: int
    head_goal: tuple[float, float, float]
    """(x, y, θ) the goal region's head is told."""
    costs: dict[int, float] | None
    """Actions from each door of the goal region to the goal (None: a room goal, reached on entering)."""
    name: str


class Resolver:
    """Goals (region names or positions) → :class:`Goal`, kept (evaluation asks again). A region name is
    resolved here; a position by the subclass's :meth:`position_goal`, on the world or on the bundle's tables."""

    def __init__(self, graph: RegionGraph):
        self.graph = graph
        self._kept: dict = {}

    def resolve(self, goal) -> Goal:
        key = goal_key(goal)
        if key not in self._kept:
            self._kept[key] = self._resolve(goal)
        return self._kept[key]

    def _resolve(self, goal) -> Goal:
        if isinstance(goal, str):
            k = self.graph.region_index(goal)
            return Goal(k, self.graph.regions[k].centre, None, goal)
        values = np.asarray(goal, dtype=np.float64).ravel()
        if len(values) < 2 or not np.isfinite(values[:2]).all():
            raise ConfigError(f"goal: expected a region name or (x, y[, θ]), got {goal!r}")
        return self.position_goal(values[:2])

    def position_goal(self, xy: np.ndarray) -> Goal:
        """The goal at position ``xy`` (2,) metres: its cell's region, centre and door costs."""
        raise NotImplementedError

    @staticmethod
    def cell_goal(region: int, xy, costs: dict[int, float]) -> Goal:
        x, y = (float(v) for v in xy)
        return Goal(region, (x, y, 0.0), costs, f"({x:g}, {y:g})")


class TableResolver(Resolver):
    """Position goals from precomputed tables (a bundle's ``goals.npz``): each free cell's position, region,
    and the actions from each door of its region to it — what :class:`distnav.nav.goals.GoalResolver`
    computes on the world, for every cell at once."""

    def __init__(self, graph: RegionGraph, positions: np.ndarray, cell_region: np.ndarray, door_costs: np.ndarray,
                 step: float):
        """positions (C, 2) metres; cell_region (C,) region index; door_costs (C, D) actions from the cell's
        region's i-th door (the order of ``graph.regions[r].doors``) to the cell, −1 where none; step: metres."""
        super().__init__(graph)
        self.positions, self.cell_region = np.asarray(positions, np.float64), np.asarray(cell_region, np.int64)
        self.door_costs, self.step = np.asarray(door_costs, np.float64), float(step)

    def position_goal(self, xy: np.ndarray) -> Goal:
        d2 = ((self.positions - xy) ** 2).sum(axis=1)
        cell = int(np.argmin(d2))
        if np.sqrt(d2[cell]) > self.step / 2 + 1e-6:
            raise ConfigError(f"goal ({xy[0]:g}, {xy[1]:g}) is not on a free cell of {self.graph.task_name} "
                              f"(the nearest is {np.sqrt(d2[cell]):.2f} m away)")
        k = int(self.cell_region[cell])
        costs = {d: float(c) for d, c in zip(self.graph.regions[k].doors, self.door_costs[cell]) if c >= 0}
        return self.cell_goal(k, self.positions[cell], costs)


class GoalPlanner:
    """Per robot of a batch: its goal, its plan, the goal input of the head acting now (see the module)."""

    def __init__(self, graph: RegionGraph, resolver):
        """``resolver``: ``resolve(goal) -> Goal`` (the training stack's reads the world; the runtime's, the
        bundle's tables)."""
        self.graph = graph
        self.resolver = resolver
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
                key = goal_key(goals[i])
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
