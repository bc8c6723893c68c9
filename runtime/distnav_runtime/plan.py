"""The plan of an any-goal navigator: which doors to cross, in order, to reach the goal's region.

A shortest path over the region graph (:mod:`distnav.world.graph`) whose nodes are "just through door d,
in region r" and whose edges cost the actions inside r from entering by d to crossing its next door
(``graph.lengths``). Where the robot is inside its region is not known (the navigator has no map, only the
selector's region), so a plan from the middle of a region starts with that region's mean cost to each
of its doors (``graph.from_inside``), and one from a door the robot just came through with that door's
lengths. The goal's region ends the plan; a pose goal adds the actions from each of its doors to the goal
(``goal_costs``), a room goal nothing. Plain heapq: the training stack (distnav.nav.plan re-exports it) and
the robot-side runtime plan with this one module.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass, field

from distnav_runtime.errors import DistnavError
from distnav_runtime.graph import RegionGraph


class PlanError(DistnavError):
    """No way through the doors from one region to another (the goal is in an unreachable region)."""


@dataclass
class Plan:
    """The doors to cross, in order, from ``region`` to ``goal_region``; ``cost``: its estimated actions."""

    region: int
    goal_region: int
    doors: list[int] = field(default_factory=list)
    cost: float = 0.0

    def regions(self, graph: RegionGraph) -> list[int]:
        """The regions it passes through, from its region to the goal's."""
        out = [self.region]
        for d in self.doors:
            out.append(graph.doors[d].other(out[-1]))
        return out

    def describe(self, graph: RegionGraph) -> str:
        """'office_sw → corridor_west → lobby' (the doors crossed between them)."""
        return " → ".join(graph.region_names[r] for r in self.regions(graph))


def plan_route(graph: RegionGraph, region: int, goal_region: int, entry_door: int | None = None,
               goal_costs: dict[int, float] | None = None) -> Plan:
    """The shortest plan from ``region`` (entered through ``entry_door``, or None: from anywhere in it) to
    ``goal_region``. ``goal_costs[door]``: actions from the goal region's side of ``door`` to the goal (a
    pose goal; None: a room goal, reached on entering). Raises :class:`PlanError` when no doors lead there."""
    if region == goal_region:
        return Plan(region, goal_region)
    goal_costs = goal_costs or {}
    # state: (door crossed last, region entered through it); -1 is "somewhere inside the start region"
    best: dict[tuple[int, int], float] = {(-1 if entry_door is None else entry_door, region): 0.0}
    previous: dict[tuple[int, int], tuple[int, int] | None] = {next(iter(best)): None}
    queue = [(0.0, next(iter(best)))]
    done: set[tuple[int, int]] = set()
    found: tuple[float, tuple[int, int]] | None = None
    while queue:
        cost, state = heapq.heappop(queue)
        if state in done:
            continue
        done.add(state)
        door_in, here = state
        if here == goal_region:
            total = cost + float(goal_costs.get(door_in, 0.0))
            if found is None or total < found[0]:
                found = (total, state)
            continue
        if found is not None and cost >= found[0]:
            break
        for door_out in graph.regions[here].doors:
            step = (graph.inside_length(here, door_out) if door_in < 0 else
                    float(graph.length(here, door_in, door_out)))
            if step < 0:
                continue
            nxt = (door_out, graph.doors[door_out].other(here))
            new = cost + step
            if new < best.get(nxt, float("inf")):
                best[nxt], previous[nxt] = new, state
                heapq.heappush(queue, (new, nxt))
    if found is None:
        names = graph.region_names
        raise PlanError(f"{graph.task_name}: no way through the doors from region '{names[region]}' to region "
                        f"'{names[goal_region]}'")
    doors, state = [], found[1]
    while (before := previous[state]) is not None:
        doors.append(state[0])
        state = before
    return Plan(region, goal_region, doors[::-1], found[0])


def door_between(graph: RegionGraph, a: int, b: int, prefer: int | None = None) -> int | None:
    """A door joining regions a and b (``prefer`` if it is one of them), or None where they do not touch."""
    doors = [d for d in graph.regions[a].doors if graph.doors[d].other(a) == b]
    if not doors:
        return None
    return prefer if prefer in doors else doors[0]


class Replanner:
    """One robot's plan, kept as it moves: :meth:`update` takes the region the navigator acts in now and
    returns the door its head is told to cross next (None: in the goal's region, the goal itself is the target).

    * entering the region across the plan's next door: that door is crossed, the plan goes on from it;
    * any other region (the robot strayed into a side office, or the selector answered wrong): plan again
      from there — from the door joining it to the region the plan was in, where there is one."""

    def __init__(self, graph: RegionGraph, goal_region: int, goal_costs: dict[int, float] | None = None):
        self.graph, self.goal_region, self.goal_costs = graph, goal_region, goal_costs
        self.plan: Plan | None = None
        self.region = -1
        self.replans = 0
        """Plans made after the first (the robot left the plan)."""

    def update(self, region: int) -> int | None:
        if region == self.goal_region:
            if self.region >= 0 and region != self.region and not self._crossing(region):
                self.replans += 1  # arrived where the plan did not lead (a selector's wrong answer, or luck)
            self.plan, self.region = Plan(region, region), region
            return None
        if self.plan is not None and region == self.region and self.plan.doors:
            return self.plan.doors[0]
        entry = None
        if self.plan is not None and self._crossing(region):  # (_crossing: never without a plan)
            entry = self.plan.doors.pop(0)  # crossed as planned
            if self.plan.doors:
                self.plan.region = region
                self.region = region
                return self.plan.doors[0]
        elif self.region >= 0:
            entry = door_between(self.graph, self.region, region)
            self.replans += 1
        self.plan = plan_route(self.graph, region, self.goal_region, entry, self.goal_costs)
        self.region = region
        return self.plan.doors[0] if self.plan.doors else None

    def _crossing(self, region: int) -> bool:
        """Whether entering ``region`` is crossing the plan's next door."""
        if self.plan is None or not self.plan.doors:
            return False
        door = self.graph.doors[self.plan.doors[0]]
        return self.region in door.regions and region == door.other(self.region)
