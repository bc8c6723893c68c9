"""The Gymnasium environment: discrete indoor navigation from egocentric RGB images.

``gymnasium.make("distnav/Task1-v0")``, ``"distnav/Task2-v0"``, or
``gymnasium.make("distnav/Nav-v0", task=<1 | 2 | "real" | path.yaml>)``.

* Observation — Dict: ``image`` (H, W, 3) uint8; ``goal`` (3,) float32, the task's goal
  (x, y, θ) in the global frame, metres/radians; ``last_action`` (3,) float32, the displacement the
  last action actually made in robot coordinates (x_r forward, y_r left, θ_r), zeros at reset and
  after a blocked forward.
* Action — Discrete(3): 0 forward one step, 1 turn left, 2 turn right. A blocked forward does
  nothing and counts as a hit (collision).
* Reward — +10 on reaching the target, −0.01 otherwise (paper Eq. 1). With ``reward_shaping=c > 0``,
  plus c·(d(s) − d(s')), d the geodesic distance to the target in actions (Habitat's PointNav
  progress reward; it telescopes to c·d(start) along any path, so it cannot be farmed); with
  ``turn_penalty=p > 0``, minus p for each turn (a look around is otherwise nearly free). Terminated
  at the target; truncated at ``max_episode_steps``. A region env that the robot leaves another way than
  by its exit truncates the episode (``leave_region="truncate"``, the learner bootstraps from the
  critic's value there) or ends it as a failure (``"fail"``: terminated, no bootstrap; ``"fail-timeout"``:
  also charged −0.01 for each step left to ``max_episode_steps``, so that under the sparse reward walking
  out is never cheaper than searching until the limit — with ``"fail"`` it is, and a goal region's head
  learns to leave at once; docs/design-notes.md, 2026-12-18, ``--leave-region fail-timeout``).
* Frame — z up, x/y metres, θ radians counterclockwise from +x (turning left adds the turn angle).
* Region env (``region=name``) — random starts in that region, target = the region's exit
  (distnav.world.regions: its last cells on the way to the next region), or with
  ``region_target="past-exit"`` the next region's cells one forward move past them, so the step
  across the door is the region's to learn; the ``goal`` observation is still the task's global goal. With
  ``entry_starts=p``, an episode starts with probability p where the route enters the region
  (:meth:`World.entry_poses`: the task's start, or one forward move past the previous region's
  exit); for the whole task (``start="random"``), at the task's start.
* Any goal (``goal="random"``) — every reset draws the episode's target: for the whole task a random
  cell of the regions it plays in; for a region env one of its doors (success on crossing it — its
  far-side cells with ``region_target="past-exit"``, else its last cells before it — and the ``goal``
  observation is the door's target pose, distnav.world.graph) or a random cell inside the region
  (the observation: that cell, θ 0) — ``inside_share`` of the episodes (half), the doors alike likely. ``reset(options={"goal":
  ...})`` sets one episode's target: a region name, (x, y) or (x, y, θ) (:meth:`NavEnv.target_for`).
* info — ``pose``, ``cell``, ``region``, ``collisions``, ``geodesic_distance`` (actions to the
  target), ``is_success``, ``target`` (which: 'goal', 'exit', 'door <id>', 'cell <index>', a region).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from distnav.config import PAPER_ENV, EnvOptions, TaskConfig, load_task, stable_hash, to_dict
from distnav.errors import ConfigError
from distnav.world.grid import FORWARD, LEFT, RIGHT
from distnav.world.motion import Motion, dead_reckon, nearest_pose, wrap
from distnav.world.render import Renderer
from distnav.world.world import World

GOAL_REWARD = 10.0
STEP_REWARD = -0.01
ACTION_NAMES = ("forward", "left", "right")


_WORLDS: dict[str, World] = {}
"""One World per (task, agent) in a process: envs of the same task share grid and cache."""


def load_world(task: Any, resolution: int | None = None) -> World:
    """The process-wide :class:`World` of ``task`` (loaded once per task and resolution)."""
    cfg = load_task(task, resolution=resolution)
    key = stable_hash(to_dict(cfg))
    if key not in _WORLDS:
        _WORLDS[key] = World.load(cfg)
    return _WORLDS[key]


@dataclass
class Target:
    """What an episode must reach, and what the ``goal`` observation says of it."""

    poses: np.ndarray
    """(N,) bool: the poses that end the episode successfully."""
    distances: np.ndarray
    """(N,) int32: fewest actions from each pose to one of them (−1: unreachable)."""
    goal: np.ndarray
    """(3,) float32 (x, y, θ) global frame: the observation's goal."""
    name: str
    """'goal' (the task's), 'exit' (a region's on the task's route), 'door <id>', 'cell <index>' or a region's name."""


class NavEnv(gym.Env):
    """Navigate a task's scene (or one region of it) from camera images. See the module docstring."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}

    def __init__(
        self,
        task: int | str | TaskConfig = 1,
        region: str | None = None,
        resolution: int | None = None,
        backend: str = "auto",
        cache: bool = True,
        max_episode_steps: int = PAPER_ENV.max_episode_steps,
        start: str = PAPER_ENV.start,
        render_mode: str | None = None,
        world: World | None = None,
        reward_shaping: float = PAPER_ENV.reward_shaping,
        turn_penalty: float = PAPER_ENV.turn_penalty,
        leave_region: str = PAPER_ENV.leave_region,
        entry_starts: float = PAPER_ENV.entry_starts,
        region_target: str = PAPER_ENV.region_target,
        goal: str = PAPER_ENV.goal,
        inside_share: float = PAPER_ENV.inside_share,
        motion: str = PAPER_ENV.motion,
        actuation_noise: str = PAPER_ENV.actuation_noise,
        noise_multiplier: float = PAPER_ENV.noise_multiplier,
        views: str = PAPER_ENV.views,
    ):
        self.options = EnvOptions(max_episode_steps=max_episode_steps, start=start, reward_shaping=reward_shaping,
                                  turn_penalty=turn_penalty, leave_region=leave_region, entry_starts=entry_starts, region_target=region_target,
                                  goal=goal, inside_share=inside_share, motion=motion, actuation_noise=actuation_noise,
                                  noise_multiplier=noise_multiplier, views=views).validate()
        if render_mode not in (None, "rgb_array"):
            raise ConfigError(f"render_mode: {render_mode!r} is not supported (use 'rgb_array')")
        self.world = world if world is not None else load_world(task, resolution)
        self.task = self.world.task
        self.grid = self.world.grid
        self.region = region
        self.region_id = None if region is None else self.world.region_index(region)
        self.max_episode_steps = int(max_episode_steps)
        self.start_mode = "random" if region is not None else start
        self.render_mode = render_mode
        self.backend = backend
        self.reward_shaping = float(reward_shaping)
        self.turn_penalty = float(turn_penalty)
        self.leave_region = leave_region
        self.goal_mode = goal
        res = self.task.agent.resolution
        lo, hi = self.grid.positions.min(axis=0), self.grid.positions.max(axis=0)
        reach = 1.5 * self.grid.step  # a diagonal step is √2 steps long
        self.continuous = motion == "continuous"
        turn_bound = 2 * np.pi if self.continuous else np.pi  # odometry's error may take a turn's reading past π
        self._motion: Motion | None = None
        if self.continuous:  # a noisy command may overshoot, slip backwards a little, or over-turn
            reach = 2.0 * self.grid.step + 1.0
            self._motion = Motion(self.grid, self.task.agent.step, self.task.agent.turn_deg, actuation_noise,
                                  noise_multiplier)
        self.observation_space = spaces.Dict(
            {
                "image": spaces.Box(0, 255, (res, res, 3), np.uint8),
                "goal": spaces.Box(
                    np.array([lo[0], lo[1], 0.0], np.float32), np.array([hi[0], hi[1], 2 * np.pi], np.float32)
                ),
                "last_action": spaces.Box(
                    np.array([-reach if self.continuous else 0.0, -reach, -turn_bound], np.float32),
                    np.array([reach, reach, turn_bound], np.float32),
                ),
            }
        )
        self.action_space = spaces.Discrete(3)

        self.region_target = region_target
        self.entry_starts = float(entry_starts)
        past_exit = region_target == "past-exit"
        targets = np.zeros(self.world.num_poses, dtype=bool)
        targets[self.world.target_poses(region, past_exit)] = True
        name = "goal" if self.region_id is None or self.world.next_region[self.region_id] < 0 else "exit"
        self._task_target = Target(targets, self.world.distances(region, past_exit), self.world.goal_xyt.copy(), name)
        self._use_target(self._task_target)
        self._targets_kept: dict[Any, Target] = {}
        if goal == "task":
            self._start_poses = self._start_candidates()
            entries = self.world.entry_poses(region)
            self._entry_poses = entries[self._dist[entries] > 0]
        else:  # starts are drawn for each episode's target (_starts_for); entries: through any door, or the start
            self._start_poses = self._entry_poses = np.zeros(0, dtype=np.int64)
            entries = (self.world.door_entry_poses(self.region_id) if self.region_id is not None
                       else self.world.entry_poses(None))
        self._entry_candidates = entries
        turn = 2.0 * np.pi / self.grid.num_headings
        self._fwd_len = self.grid.step
        self._turn = turn
        self._cache = None
        self._renderer: Renderer | None = None
        if cache:
            # Built here, in this process, when missing: `distnav scene build` builds it in parallel.
            self.world.ensure_cache(backend, progress=True, in_process=True)
            self._cache = self.world.open_cache(backend)
        self._views = None
        """With views 'dense': the denser views' cache (distnav.world.views), read at the true pose."""
        if cache and views == "dense":
            self.world.ensure_views(backend, progress=True, in_process=True)
            self._views = self.world.open_views(backend)
        self._zero = np.zeros(3, dtype=np.float32)
        self.pose = self.world.start_pose
        self.xyt: tuple[float, float, float] = tuple(float(v) for v in self.world.poses_xyt[self.pose])  # type: ignore[assignment]
        """The true pose (x, y, θ): continuous motion's state (on the lattice, the pose's cell and heading)."""
        self.belief: tuple[float, float, float] = self.xyt
        """The pose the robot believes it has: its start, dead-reckoned by odometry (on the lattice, exact)."""
        self.steps = 0
        self.collisions = 0

    # ----------------------------------------------------------------------------------------
    def _use_target(self, target: Target) -> None:
        self.target = target
        self._targets, self._dist, self._goal = target.poses, target.distances, target.goal

    def _start_candidates(self) -> np.ndarray:
        """Poses an episode may start from: reachable, not already at the target."""
        ok = (self._dist > 0)
        if self.region_id is not None:
            ok &= self.world.pose_region == self.region_id
        else:  # a whole-task episode plays in the task's regions (a shortened route: its last ones)
            ok &= np.isin(self.world.pose_region, self.world.play_regions)
        poses = np.flatnonzero(ok)
        if len(poses) == 0:
            raise ConfigError(
                f"{self.task.source or self.task.name}: region '{self.region}' has no start pose that can reach its exit"
            )
        return poses

    def _image(self, pose: int) -> np.ndarray:
        if self._cache is not None:
            # A copy: Gymnasium's contract is new observation data on every call (users keep it).
            return self._cache.images[pose].copy()
        if self._renderer is None:
            self._renderer = self.world.renderer(self.backend)
        x, y, theta = self.world.poses_xyt[pose]
        return self.world.render_pose(self._renderer, x, y, theta)

    def _obs(self, last_action: np.ndarray) -> dict[str, np.ndarray]:
        if self.continuous and self._cache is None:  # rendered where the robot truly stands, not at its lattice pose
            if self._renderer is None:
                self._renderer = self.world.renderer(self.backend)
            image = self.world.render_pose(self._renderer, *self.xyt)
        elif self._views is not None and (view := self.world.view_grid.view(*self.xyt)) >= 0:
            image = self._views.images[view].copy()  # the nearest finer pose's (none near: the lattice pose's)
        else:
            image = self._image(self.pose)
        return {"image": image, "goal": self._goal.copy(), "last_action": last_action}

    def _info(self) -> dict[str, Any]:
        if self.continuous:
            x, y, theta = self.xyt
            believed = self.belief
        else:
            x, y, theta = self.world.poses_xyt[self.pose]
            believed = (float(x), float(y), float(theta))
        cell = self.pose // self.grid.num_headings
        return {
            "pose": (float(x), float(y), float(theta)),
            "pose_estimate": believed,
            "pose_index": int(self.pose),
            "cell": int(cell),
            "region": self.world.region_names[self.world.cell_region[cell]],
            "collisions": self.collisions,
            "geodesic_distance": int(self._dist[self.pose]),
            "is_success": bool(self._targets[self.pose]),
            "target": self.target.name,
        }

    # ----------------------------------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode. ``options={"pose": index}`` or ``{"pose": (x, y, θ)}`` picks the start;
        ``{"goal": (x, y)}``, ``(x, y, θ)`` (that heading only) or a region name picks the target
        (:meth:`target_for`; else the task's, or with ``goal="random"`` one drawn for this episode)."""
        super().reset(seed=seed)
        options = options or {}
        if "goal" in options:
            target = self.target_for(options["goal"])
        elif self.goal_mode == "random":
            target = self._draw_target()
        else:
            target = self._task_target
        self._use_target(target)
        if target is self._task_target:
            starts, entries = self._start_poses, self._entry_poses
        else:
            starts, entries = self._starts_for(target)
        if "pose" in options:
            self.pose = self._resolve_pose(options["pose"])
            if self.continuous and np.ndim(options["pose"]) != 0:  # the exact pose asked for, on free floor
                x, y, theta = (float(v) for v in options["pose"])
                self.xyt = (x, y, wrap(theta))
        elif self.start_mode == "task":
            self.pose = self.world.start_pose
        elif len(entries) and self.entry_starts and self.np_random.random() < self.entry_starts:
            self.pose = int(self.np_random.choice(entries))
        else:
            self.pose = int(self.np_random.choice(starts))
        if not (self.continuous and "pose" in options and np.ndim(options["pose"]) != 0):
            self.xyt = tuple(float(v) for v in self.world.poses_xyt[self.pose])  # type: ignore[assignment]
        self.belief = self.xyt  # the start is known; from here on the robot reckons
        self.steps = 0
        self.collisions = 0
        return self._obs(self._zero.copy()), self._info()

    # ---------------------------------------------------------------------------------------- targets
    def target_for(self, goal: Any) -> Target:
        """The target a goal names: a region's name (success on entering any of its cells; the observation's
        goal is its centre cell), an (x, y) position in metres (success on reaching its cell, any heading) or
        (x, y, θ) with θ in radians, the env's frame (that heading required too). A position off the
        traversable floor is a ConfigError naming it."""
        if isinstance(goal, Target):
            return goal
        world = self.world
        if isinstance(goal, str):
            k = world.region_index(goal)
            key = ("region", k)
            if key not in self._targets_kept:
                poses = world.region_poses(k)
                mask = np.zeros(world.num_poses, dtype=bool)
                mask[poses] = True
                centre = np.array(world.graph.regions[k].centre, dtype=np.float32)
                self._targets_kept[key] = Target(mask, self.grid.distances_to(poses), centre, goal)
            return self._targets_kept[key]
        values = np.asarray(goal, dtype=np.float64).ravel()
        if len(values) not in (2, 3) or not np.isfinite(values).all():
            raise ConfigError(f"goal: expected (x, y) or (x, y, θ) in metres/radians or a region name, got {goal!r}")
        cell = world.goal_cell_of(values[:2])
        if len(values) == 2:
            return self._cell_target(cell)
        pose = cell * self.grid.num_headings + self.grid.nearest_heading(values[2])
        mask = np.zeros(world.num_poses, dtype=bool)
        mask[pose] = True
        x, y = self.grid.positions[cell]
        theta = self.grid.heading_angle(pose % self.grid.num_headings)
        return Target(mask, self.grid.distances_to(np.array([pose])), np.array([x, y, theta], dtype=np.float32),
                      f"cell {cell}")

    def _draw_target(self) -> Target:
        """``goal="random"``: a region env draws a cell inside it (``inside_share`` of the episodes) or one
        of its doors, each alike likely (crossing it out of the region); the whole task draws a cell of the
        regions it plays in."""
        world = self.world
        if self.region_id is None:
            cells = np.flatnonzero(np.isin(world.cell_region, world.play_regions))
            if self.start_mode == "task":
                cells = cells[cells != world.start_pose // self.grid.num_headings]
            return self._cell_target(int(self.np_random.choice(cells)))
        doors = world.graph.regions[self.region_id].doors
        if not doors or self.np_random.random() < self.options.inside_share:
            return self._cell_target(int(self.np_random.choice(np.flatnonzero(world.cell_region == self.region_id))))
        return self.door_target(doors[int(self.np_random.integers(len(doors)))])

    def door_target(self, door_id: int) -> Target:
        """The target of leaving this region env's region by door ``door_id`` of the region graph (what a
        ``goal="random"`` episode draws; ``reset(options={"goal": env.door_target(d)})`` plays it)."""
        world = self.world
        door = world.graph.doors[door_id]
        if self.region_id is None or self.region_id not in door.regions:
            raise ConfigError(f"door {door_id} ({' ↔ '.join(world.region_names[k] for k in door.regions)}) is not "
                              f"a door of this env's region ({self.region})")
        key = ("door", door.id)
        if key not in self._targets_kept:
            past_exit = self.region_target == "past-exit"
            mask = np.zeros(world.num_poses, dtype=bool)
            mask[world.door_targets(door, self.region_id, past_exit)] = True
            self._targets_kept[key] = Target(mask, world.door_distances(door, self.region_id, past_exit),
                                             np.array(door.target(self.region_id), dtype=np.float32), f"door {door.id}")
        return self._targets_kept[key]

    def _cell_target(self, cell: int) -> Target:
        h = self.grid.num_headings
        mask = np.zeros(self.world.num_poses, dtype=bool)
        mask[cell * h: (cell + 1) * h] = True
        x, y = self.grid.positions[cell]
        return Target(mask, self.world.cell_distances(cell), np.array([x, y, 0.0], dtype=np.float32), f"cell {cell}")

    def _starts_for(self, target: Target) -> tuple[np.ndarray, np.ndarray]:
        """(starts, entry starts) of an episode with ``target``: the poses of the env's region (the whole task:
        of the regions it plays in) that can reach it and are not on it."""
        region = self.world.pose_region
        here = (region == self.region_id) if self.region_id is not None else np.isin(region, self.world.play_regions)
        starts = np.flatnonzero(here & (target.distances > 0))
        if len(starts) == 0:
            raise ConfigError(f"{self.task.source or self.task.name}: no start pose {'in region ' + repr(self.region) if self.region else ''} "
                              f"can reach the target {target.name}")
        entries = self._entry_candidates[target.distances[self._entry_candidates] > 0]
        return starts, entries

    def _resolve_pose(self, pose) -> int:
        if np.ndim(pose) == 0:
            index = int(pose)
            if not 0 <= index < self.world.num_poses:
                raise ConfigError(f"pose index {index} is out of range (0..{self.world.num_poses - 1})")
            return index
        x, y, theta = pose
        if self.continuous:
            if not bool(self.grid.point_is_free(np.array([x, y], dtype=np.float64))):
                raise ConfigError(f"pose ({x}, {y}) is not on free floor (the robot's disc would touch an obstacle)")
            index = nearest_pose(self.grid, (float(x), float(y), float(theta)))
            if index < 0:
                raise ConfigError(f"pose ({x}, {y}) sees no traversable cell within two steps")
            return index
        cell, d = self.grid.nearest_cell((x, y))
        if d > self.grid.step / 2:
            raise ConfigError(f"pose ({x}, {y}) is not on a traversable cell")
        return cell * self.grid.num_headings + self.grid.nearest_heading(theta)

    def step(self, action):
        action = int(action)
        if not 0 <= action < 3:
            raise ValueError(f"invalid action {action}: use 0 (forward), 1 (left), 2 (right)")
        before = self.pose
        if self._motion is not None:
            moved = self._continuous_step(action)
        elif (nxt := int(self.grid.next_pose[self.pose, action])) < 0:
            self.collisions += 1
            moved = self._zero.copy()
        else:
            self.pose = nxt
            if action == FORWARD:
                moved = np.array([self._fwd_len * self._forward_scale(), 0.0, 0.0], dtype=np.float32)
            else:
                moved = np.array([0.0, 0.0, self._turn if action == LEFT else -self._turn], dtype=np.float32)
        self.steps += 1
        success = bool(self._targets[self.pose])
        reward = GOAL_REWARD if success else STEP_REWARD
        if self.reward_shaping:
            reward += self.reward_shaping * float(self._dist[before] - self._dist[self.pose])
        if action != FORWARD:
            reward -= self.turn_penalty
        left_region = bool(
            self.region_id is not None and not success and self.world.pose_region[self.pose] != self.region_id
        )
        # Python bools and float, not NumPy scalars: Gymnasium's API says bool, and checkers (SB3's) insist.
        failed = left_region and self.leave_region != "truncate"
        if failed and self.leave_region == "fail-timeout":
            reward += STEP_REWARD * (self.max_episode_steps - self.steps)
        terminated = bool(success or failed)
        truncated = bool((not terminated) and (left_region or self.steps >= self.max_episode_steps))
        info = self._info()
        info["left_region"] = left_region
        return self._obs(moved), float(reward), terminated, truncated, info

    def _continuous_step(self, action: int) -> np.ndarray:
        """Carry out ``action`` under continuous motion → the odometry's reading (the ``last_action``
        observation): the true pose moves (distnav.world.motion), the believed one by what the wheels measured,
        and :attr:`pose` becomes the lattice pose the true one reads as (its view, region and distances)."""
        assert self._motion is not None
        step = self._motion.move(self.xyt, action, self.np_random)
        self.xyt = step.pose
        self.belief = dead_reckon(self.belief, step.odometry)
        self.collisions += int(step.hit)
        index = nearest_pose(self.grid, self.xyt)
        if index < 0:  # no lattice cell in sight within two steps (a nook the lattice never reached): the nearest
            cell, _ = self.grid.nearest_cell(self.xyt[:2])
            index = cell * self.grid.num_headings + self.grid.nearest_heading(self.xyt[2])
        self.pose = index
        return np.asarray(step.odometry, dtype=np.float32)

    def _forward_scale(self) -> float:
        """1 for axis moves, √2 for diagonal ones (45° turns)."""
        h = self.pose % self.grid.num_headings
        return float(np.sqrt(2.0)) if (self.grid.num_headings == 8 and h % 2 == 1) else 1.0

    # ----------------------------------------------------------------------------------------
    def oracle_action(self) -> int:
        """The next action along a shortest path to the target (forward, left, right tie order)."""
        best, best_d = LEFT, None
        for action in (FORWARD, LEFT, RIGHT):
            nxt = self.grid.next_pose[self.pose, action]
            if nxt < 0 or self._dist[nxt] < 0:
                continue
            if best_d is None or self._dist[nxt] < best_d:
                best, best_d = action, self._dist[nxt]
        return int(best)

    def render(self):
        if self.render_mode == "rgb_array":
            return self._image(self.pose).copy()
        return None

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close()

