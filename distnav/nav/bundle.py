"""An exported navigator bundle (distnav_runtime) in the simulator: `distnav evaluate --bundle DIR`.

:class:`BundlePolicy` is evaluation's :class:`~distnav.nav.protocols.Policy` over the robot-side runtime: one
:class:`distnav_runtime.Navigator` per trial of a lockstep batch, all sharing the bundle's ONNX sessions, each
fed its frame and odometry as a robot would be (batch 1, one call per robot and step). :func:`bundle_world`
rebuilds the world the bundle's policy was trained in and checks that it is the task's.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from distnav.config import TaskConfig, from_dict, load_task
from distnav.errors import DistnavError
from distnav.runs import task_hash
from distnav.world.world import World
from distnav_runtime.bundle import MANIFEST, Bundle
from distnav_runtime.goals import goal_key
from distnav_runtime.navigator import Navigator


def bundle_world(bundle: Bundle, task: Any) -> World:
    """The world of ``task`` (its scene, start and goal) with the bundle's agent and regions; a bundle exported
    for another task is one DistnavError."""
    where = bundle.folder / MANIFEST
    trained = from_dict(TaskConfig, bundle.manifest.training_task, f"{where}: training_task")
    wanted = load_task(task)
    run_task = dataclasses.replace(wanted, agent=trained.agent, regions=trained.regions,
                                   route_regions=trained.route_regions)
    world = World.load(run_task)
    if task_hash(world) != bundle.manifest.task.hash:
        raise DistnavError(f"{where}: exported from a run trained on {bundle.manifest.task.name}, which does "
                           f"not match the task given ({run_task.source or run_task.name}): the scene, start or goal differ")
    return world


class BundlePolicy:
    """The runtime's navigators, one per trial (see the module docstring)."""

    def __init__(self, bundle: Bundle | str | Path, *, sample: bool = True, seed: int = 0, relocalise: bool = False,
                 temperature: float = 1.0, after_hit: str | None = None):
        self.bundle = bundle if isinstance(bundle, Bundle) else Bundle.load(bundle)
        self.temperature, self.after_hit = float(temperature), after_hit
        self.relocalise = bool(relocalise)
        self.name = f"bundle {self.bundle.folder.name}"
        self.sample, self.seed = bool(sample), int(seed)
        self.has_selector = self.bundle.manifest.selector.kind is not None
        self.region_names = self.bundle.manifest.region_names
        self.reset(1)

    def reset(self, batch: int, seed: int | None = None, start=None) -> None:
        seed = self.seed if seed is None else int(seed)
        self.robots = [Navigator(self.bundle, sample=self.sample, seed=seed + i, relocalise=self.relocalise,
                                 temperature=self.temperature, after_hit=self.after_hit) for i in range(batch)]
        self.starts = None if start is None else np.asarray(start, dtype=np.float64).reshape(batch, -1)
        self.goals: list = [None] * batch
        self.selected = np.full(batch, -1, dtype=np.int64)

    @property
    def pose(self) -> np.ndarray:
        """(B, 3) each robot's believed pose (NaN: no start given)."""
        return np.stack([robot.pose for robot in self.robots])

    @property
    def plan_doors(self) -> np.ndarray | None:
        doors = []
        for robot in self.robots:  # one bundle: every robot has a planner (an any-goal bundle's) or none has
            if robot.planner is None:
                return None
            doors.append(robot.planner.doors[0])
        return np.array(doors, dtype=np.int64)

    def act_batch(self, images: np.ndarray, goals: np.ndarray, rows: np.ndarray,
                  last_actions: np.ndarray | None = None) -> np.ndarray:
        actions = np.zeros(len(rows), dtype=np.int64)
        for k, row in enumerate(rows):
            robot = self.robots[row]
            key = goal_key(goals[k])
            if key != self.goals[row]:  # a trial's first step: its goal (as the env observes it) and its start
                self.goals[row] = key
                x, y, theta = (float(v) for v in goals[k])
                robot.reset(goal=(x, y, float(np.rad2deg(theta))),
                            start=None if self.starts is None else self.starts[row])
            actions[k] = robot.act(images[k], None if last_actions is None else last_actions[k])
            self.selected[row] = robot.current
        return actions


# -------------------------------------------------------------------------------------------- parity
@dataclass
class Trajectory:
    """A recorded walk: each step's camera frame and the odometry that led to it, from a known start."""

    frames: np.ndarray
    """(T, H, W, 3) uint8."""
    moved: np.ndarray
    """(T, 3) float32: the displacement (x_r, y_r, θ_r) the action before each frame made (zeros first)."""
    start: tuple[float, float, float]
    """(x, y metres, θ degrees) of the first frame."""
    regions: np.ndarray
    """(T,) the world's region index of each frame's pose."""


def record_trajectory(world, steps: int, seed: int = 0, explore: float = 0.2, cache: bool = True,
                      motion: dict | None = None) -> Trajectory:
    """``steps`` frames of a walk through ``world``: the shortest-path oracle to a region drawn at random, then
    to another, ..., a share ``explore`` of its actions random (so that it hits walls and dithers in doorways,
    where navigators disagree if they ever do). The frames come from the world's observation cache (built
    first if need be), or with ``cache=False`` from the same renderer, pose by pose (a large scene's walk
    without rendering every pose of it). ``motion``: NavEnv's motion keywords (continuous, its noise): the
    odometry recorded is then the noisy wheels' reading."""
    from distnav.env import NavEnv

    rng = np.random.default_rng(seed)
    env = NavEnv(world.task, world=world, max_episode_steps=10 * steps, cache=cache, **(motion or {}))
    obs, info = env.reset(seed=seed, options={"goal": world.region_names[-1]})
    x, y, theta = info["pose"]
    frames, moved, regions = [obs["image"]], [obs["last_action"]], [world.cell_region[info["cell"]]]
    while len(frames) < steps:
        action = int(rng.integers(3)) if rng.random() < explore else env.oracle_action()
        obs, _, terminated, truncated, info = env.step(action)
        frames.append(obs["image"])
        moved.append(obs["last_action"])
        regions.append(world.cell_region[info["cell"]])
        if terminated or truncated:  # on to another region, from where it stands
            others = [n for n in world.region_names if n != info["region"]]
            here = tuple(info["pose"]) if env.continuous else info["pose_index"]
            obs, info = env.reset(options={"pose": here, "goal": others[rng.integers(len(others))]})
    env.close()
    return Trajectory(np.stack(frames), np.stack(moved).astype(np.float32), (x, y, float(np.rad2deg(theta))),
                      np.asarray(regions, dtype=np.int64))


@dataclass
class Parity:
    """How alike the training stack's navigator and the runtime's chose along one trajectory."""

    steps: int
    region_mismatches: int
    """Steps where the two acted with different regions."""
    action_mismatches: int
    """Steps where their greedy actions differed."""
    logits_close: bool
    """Every step's logits and value within rtol 1e-3, atol 1e-5."""
    max_logit_diff: float
    max_value_diff: float
    max_state_diff: float
    """Largest difference of any head's LSTM state (h, c) after the whole trajectory."""
    regions_acted: int
    """Distinct regions the navigators acted in (a walk that never switches proves little)."""
    max_pose_diff: float = 0.0
    """Largest distance between the two navigators' believed positions (dead-reckoned, re-localised), metres."""

    def passed(self, state_tol: float = 1e-4, pose_tol: float = 1e-3) -> bool:
        return (self.region_mismatches == 0 and self.action_mismatches == 0 and self.logits_close
                and self.max_state_diff <= state_tol and self.max_pose_diff <= pose_tol)


def compare_navigators(nav, robot: Navigator, trajectory: Trajectory, goal=None, task_goal=None) -> Parity:
    """Step ``nav`` (a distnav.nav.navigator.Navigator, greedy) and ``robot`` (the runtime's, greedy) on the same
    frames and odometry. ``goal``: an any-goal goal (a region name or (x, y[, θ°])) for both; ``task_goal``: the
    (3,) goal observation a route navigator is given each step (the task's)."""
    nav.reset(goal=goal, start=trajectory.start)
    robot.reset(goal=goal, start=trajectory.start)
    regions = actions = 0
    close, logit_diff, value_diff, pose_diff = True, 0.0, 0.0, 0.0
    seen = set()
    for frame, moved in zip(trajectory.frames, trajectory.moved):
        a = nav.act(frame, None if goal is not None else task_goal, moved)
        b, info = robot.act(frame, odometry=moved, info=True)
        mine, theirs = nav.region_names[int(nav.selected[0])], info["region"]
        regions += int(mine != theirs)
        actions += int(a != b)
        seen.add(theirs)
        got, want = np.asarray(info["logits"]), nav.logits[0]
        close &= bool(np.allclose(got, want, rtol=1e-3, atol=1e-5)
                      and np.isclose(info["value"], nav.values[0], rtol=1e-3, atol=1e-5))
        logit_diff = max(logit_diff, float(np.abs(got - want).max()))
        if np.isfinite(robot.pose).all():
            pose_diff = max(pose_diff, float(np.hypot(*(robot.pose[:2] - nav.pose[0, :2]))))
        value_diff = max(value_diff, abs(info["value"] - float(nav.values[0])))
    state = max(float(np.abs(robot.hidden[name][k] - nav.hidden[name][k]).max())
                for name in nav.head_names for k in (0, 1))
    return Parity(len(trajectory.frames), regions, actions, close, logit_diff, value_diff, state, len(seen), pose_diff)
