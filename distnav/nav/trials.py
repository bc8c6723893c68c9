"""The trial loop of evaluation: trials of one policy in lockstep batches.

A *trial* starts at the task's start pose (or, with ``starts="random"``, at a pose drawn from the
trial's seed among all that can reach the goal) and ends at the goal (success) or after ``max_steps``
actions; the policy samples its actions. Trials run in lockstep batches (one env per trial, one
batched forward per step; the same seed and batch size give the same trials). A policy is any
:class:`~distnav.nav.protocols.Policy`, such as the :class:`~distnav.nav.navigator.Navigator` and
the reference policies of :mod:`distnav.nav.policies`; each trial is one
:class:`~distnav.nav.metrics.TrialResult`.
"""

from __future__ import annotations

from typing import cast

import numpy as np
from tqdm import tqdm

from distnav.env import NavEnv
from distnav.errors import DistnavError
from distnav.nav.episodes import episode_options, path_metres
from distnav.nav.metrics import TrialResult
from distnav.nav.protocols import Policy
from distnav.world.world import World

START_TEXT = {"task": "the task's start", "random": "random starts (the same for every row)"}
"""How the report names each kind of start (:data:`distnav.nav.STARTS`)."""


def make_trial_envs(world: World, count: int, max_steps: int, backend: str = "auto", starts: str = "task",
                    motion: dict | None = None) -> list:
    """``count`` envs of ``world`` starting at the task's start (``starts="random"``: at a pose drawn
    uniformly from those that can reach the goal, from the trial's seed), truncated after ``max_steps``;
    ``motion``: their motion keywords (:meth:`distnav.nav.settings.EvaluationSettings.motion_options`)."""
    world.ensure_cache(backend, progress=True)
    if (motion or {}).get("views") == "dense":  # rendered in parallel here, not by the first env alone
        world.ensure_views(backend, progress=True)
    return [NavEnv(world.task, world=world, backend=backend, max_episode_steps=max_steps, start=starts,
                   **(motion or {})) for _ in range(count)]


def _region_map(policy: Policy, world: World) -> np.ndarray | None:
    """Selector class index → world region index, or None for a policy without a selector."""
    if not policy.has_selector:
        return None
    names = list(policy.region_names)
    unknown = [n for n in names if n not in world.region_names]
    if unknown:
        raise DistnavError(f"the selector's regions {unknown} are not regions of task '{world.task.name}'")
    return np.array([world.region_names.index(n) for n in names], dtype=np.int64)


def run_trials(
    policy: Policy, envs: list, trials: int, seed: int = 0, progress: bool = True, desc: str = "",
    episodes: list[dict] | None = None,
) -> list[TrialResult]:
    """Run ``trials`` trials of ``policy`` in lockstep batches of ``len(envs)``.

    Each batch reseeds the policy with ``seed`` + the index of its first trial, so the same seed and
    batch size give the same trials. ``episodes`` (:mod:`distnav.nav.episodes`): trial i plays episode i,
    its start and its goal.
    """
    world = envs[0].unwrapped.world
    region_map = _region_map(policy, world)
    pose_region = world.pose_region
    h = world.grid.num_headings
    results: list[TrialResult] = []
    # The bar counts the step budget (trials × max steps); a trial ending early adds its unused steps.
    max_steps = envs[0].unwrapped.max_episode_steps
    # The bar's label: ``desc``, else the policy's name if it has one (the reference policies do).
    bar = tqdm(total=trials * max_steps, desc=desc or getattr(policy, "name", "trials"), unit="step",
               disable=not progress, leave=False, unit_scale=True)
    finished, successes = 0, 0
    metres_to: dict[bytes, np.ndarray] = {}  # target cells → metres from every cell (the route's: one target)
    try:
        for first in range(0, trials, len(envs)):
            n = min(len(envs), trials - first)
            obs, poses, shortest, starts = [], [], np.zeros(n, np.int64), np.zeros((n, 3))
            selected: list[list[int]] = []
            shortest_metres = np.zeros(n)
            taken: list[list[int]] = [[] for _ in range(n)]
            doors: list[list[int]] = [[] for _ in range(n)]
            walked = np.zeros(n)  # metres the true pose moved (continuous motion: not the lattice path's)
            where: list[tuple[float, float]] = [(0.0, 0.0)] * n
            continuous = envs[0].unwrapped.continuous
            path: list[list] = [[] for _ in range(n)]  # continuous motion: the true and the believed poses
            belief: list[list] = [[] for _ in range(n)]
            for i in range(n):
                options = None if episodes is None else episode_options(episodes[first + i])
                o, info = envs[i].reset(seed=seed + first + i, options=options)
                obs.append(o)
                poses.append([info["pose_index"]])
                where[i] = info["pose"][:2]
                selected.append([])
                shortest[i] = info["geodesic_distance"]
                shortest_metres[i] = metres_to_goal(envs[i].unwrapped, metres_to)[info["pose_index"] // h]
                starts[i] = info["pose"]
                if continuous:
                    path[i].append(np.asarray(info["pose"], dtype=np.float64))
                    belief[i].append(np.asarray(info["pose"], dtype=np.float64))
            starts[:, 2] = np.rad2deg(starts[:, 2])
            policy.reset(n, seed + first, start=starts)
            batch_results: list[TrialResult | None] = [None] * n
            active = np.ones(n, dtype=bool)
            while active.any():
                rows = np.flatnonzero(active)
                images = np.stack([obs[i]["image"] for i in rows])
                goals = np.stack([obs[i]["goal"] for i in rows])
                last_actions = np.stack([obs[i]["last_action"] for i in rows])
                actions = np.asarray(policy.act_batch(images, goals, rows, last_actions=last_actions))
                chosen = None if region_map is None else region_map[np.asarray(policy.selected)[rows]]
                # The plan's next door of each row (an any-goal navigator; None: a policy without a plan).
                plan_doors = getattr(policy, "plan_doors", None)
                told = None if plan_doors is None else np.asarray(plan_doors)[rows]
                for k, i in enumerate(rows.tolist()):
                    if chosen is not None:
                        selected[i].append(chosen[k])
                    taken[i].append(int(actions[k]))
                    if told is not None:
                        doors[i].append(int(told[k]))
                    obs[i], _, terminated, truncated, info = envs[i].step(int(actions[k]))
                    poses[i].append(info["pose_index"])
                    walked[i] += float(np.hypot(info["pose"][0] - where[i][0], info["pose"][1] - where[i][1]))
                    where[i] = info["pose"][:2]
                    if continuous:
                        mine = getattr(policy, "pose", None)  # the navigator's belief of the pose it acted from
                        if mine is not None and np.isfinite(mine[i]).all():
                            belief[i][-1] = np.asarray(mine[i], dtype=np.float64)
                        path[i].append(np.asarray(info["pose"], dtype=np.float64))
                        # the new pose's belief: the env's dead reckoning until the navigator reads it next step
                        belief[i].append(np.asarray(info["pose_estimate"], dtype=np.float64))
                    if terminated or truncated:
                        active[i] = False
                        left = float(metres_to_goal(envs[i].unwrapped, metres_to)[info["pose_index"] // h])
                        result = trial_result(world, info, poses[i], int(shortest[i]), float(shortest_metres[i]),
                                               left, None if chosen is None else selected[i], pose_region,
                                               taken[i], None if told is None else doors[i],
                                               walked[i] if continuous else None,
                                               path[i] if continuous else None, belief[i] if continuous else None)
                        batch_results[i] = result
                        bar.update(max_steps - result.actions)
                        finished += 1
                        successes += int(result.success)
                bar.update(len(rows))
                bar.set_postfix_str(f"{finished}/{trials} trials, {successes} successes", refresh=False)
            results.extend(cast("list[TrialResult]", batch_results))  # every row has ended: none is None
    finally:
        bar.close()
    return results


def metres_to_goal(env: NavEnv, known: dict[bytes, np.ndarray]) -> np.ndarray:
    """(C,) metres from every cell to the cells of ``env``'s present target (``known``: those computed so far)."""
    cells = np.unique(np.flatnonzero(env.target.poses) // env.grid.num_headings)
    key = cells.tobytes()
    if key not in known:
        known[key] = env.grid.metres_to(cells)
    return known[key]


def trial_result(world: World, info: dict, poses: list[int], shortest: int, shortest_metres: float,
                  final_metres: float, selected: list[int] | None, pose_region: np.ndarray, taken: list[int],
                  doors: list[int] | None, walked_metres: float | None = None,
                  path_xyt: list | None = None, believed_xyt: list | None = None) -> TrialResult:
    """The record of a trial that just ended with the env's ``info``; ``walked_metres``: the metres its true pose
    moved (continuous motion), else those of its lattice path; ``path_xyt``, ``believed_xyt``: its true and
    believed poses, start first (continuous motion)."""
    visited = np.asarray(poses, dtype=np.int64)
    return TrialResult(
        success=bool(info["is_success"]),
        actions=len(visited) - 1,
        collisions=int(info["collisions"]),
        shortest=shortest,
        final_distance=int(info["geodesic_distance"]),
        poses=visited,
        selected=None if selected is None else np.asarray(selected, dtype=np.int64),
        true_regions=pose_region[visited[:-1]].astype(np.int64),
        taken=np.asarray(taken, dtype=np.int64),
        doors=None if doors is None else np.asarray(doors, dtype=np.int64),
        shortest_metres=shortest_metres,
        walked_metres=path_metres(world, visited) if walked_metres is None else walked_metres,
        final_metres=0.0 if info["is_success"] else final_metres,
        path_xyt=None if path_xyt is None else np.asarray(path_xyt, dtype=np.float64),
        believed_xyt=None if believed_xyt is None else np.asarray(believed_xyt, dtype=np.float64),
    )

