"""The navigator on a robot: a bundle's encoder, selector and region heads, stepped one camera frame at a time.

Each step is the training stack's navigator's (distnav.nav.navigator): both step through one core
(:class:`~distnav_runtime.core.NavigatorCore`), here over the bundle's ONNX graphs (:class:`BundleBackend`), so
the two choose alike (a parity test holds them to it): the encoder embeds the frame; the selector answers a region; the
region acted in is the most frequent of its last ``smooth_k`` answers (:func:`~distnav_runtime.rules.majority_recent`);
a head switched into starts from a zero LSTM state (``switch_rule`` 'reset'); an any-goal bundle tells the head
the next door of the plan to the goal's region (:mod:`distnav_runtime.goals`); the robot's pose is dead-reckoned
from the start pose and the odometry (:func:`~distnav_runtime.rules.dead_reckon`) for heads that read their goal
relative to the robot, and with ``relocalise`` corrected each step from the bundle's embedding database
(:mod:`distnav_runtime.relocalise`)::

    nav = Navigator.load("navigator/", relocalise=True)
    nav.reset(goal="office_n2", start=(2.0, 3.2, 90))    # any-goal bundle; or a pose (x, y, θ°); None: the task's
    odometry = None                                       # (dx forward, dy left, dθ) the wheels measured last move
    while True:
        action, info = nav.act(camera_frame(), odometry=odometry, info=True)   # 0 forward, 1 left, 2 right
        odometry = drive(action)
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from distnav_runtime.bundle import Bundle
from distnav_runtime.core import NavigatorCore
from distnav_runtime.errors import BundleError, ConfigError
from distnav_runtime.goals import GoalPlanner
from distnav_runtime.relocalise import Relocaliser, RelocaliseSettings
from distnav_runtime.rules import AFTER_HIT, TURN


def _softmax(logits: np.ndarray) -> np.ndarray:
    z = np.exp(logits - logits.max())
    return z / z.sum()


class Navigator:
    """One robot's navigator over a loaded :class:`~distnav_runtime.bundle.Bundle` (see the module docstring)."""

    def __init__(self, bundle: Bundle, *, sample: bool = False, seed: int = 0,
                 relocalise: bool | RelocaliseSettings = False, temperature: float = 1.0,
                 after_hit: str | None = None):
        """``sample``: draw each action from the policy (as `distnav evaluate` does) instead of the most likely
        one. ``relocalise``: correct the dead-reckoned pose each step from the bundle's embedding database (True:
        the database's default settings, :func:`~distnav_runtime.relocalise.settings_for`). ``temperature``: sampled
        actions come from softmax(logits / temperature). ``after_hit``: 'turn' masks forward after a forward that
        moved nowhere (the odometry reads zeros), 'any' does not; None: as the run was trained (the manifest's
        ``vote.after_hit``). Several navigators may share one bundle (its sessions), each its own robot."""
        if not (np.isfinite(temperature) and temperature > 0):
            raise ConfigError(f"temperature: must be finite and positive, got {temperature}")
        after_hit = bundle.manifest.vote.after_hit if after_hit is None else after_hit
        if after_hit not in AFTER_HIT:
            raise ConfigError(f"after_hit: {after_hit!r} is not one of {', '.join(map(repr, AFTER_HIT))}")
        self.bundle = bundle
        manifest = bundle.manifest
        self.actions = list(manifest.actions)
        self.backend = BundleBackend(bundle)
        self.head_names = list(self.backend.head_names)
        self.region_names = list(self.backend.region_names)
        self.robot_frame = self.backend.robot_frame
        self.sample, self.seed, self.temperature = bool(sample), int(seed), float(temperature)
        self.planner = (GoalPlanner(bundle.graph, bundle.resolver)
                        if bundle.graph is not None and bundle.resolver is not None else None)  # any-goal bundles
        self.relocaliser = None
        if relocalise is not False:
            if bundle.database is None:
                raise BundleError(f"{bundle.folder}: no embedding database to re-localise with: build it "
                                  "(`distnav build-db`) and export the run again")
            self.relocaliser = Relocaliser(*bundle.database, None if relocalise is True else relocalise)
        self.core = NavigatorCore(self.backend, smooth_k=int(manifest.vote.smooth_k),
                                  switch_rule=manifest.vote.switch_rule, planner=self.planner,
                                  relocaliser=self.relocaliser, mask_blocked=after_hit == TURN)
        self.smooth_k, self.switch_rule = self.core.smooth_k, self.core.switch_rule
        self.reset()

    @classmethod
    def load(cls, path: str | Path, threads: int = 1, *, sample: bool = False, seed: int = 0,
             relocalise: bool | RelocaliseSettings = False, temperature: float = 1.0,
             after_hit: str | None = None) -> "Navigator":
        """The bundle at ``path`` (checked: format version, every file's sha256), its graphs on ``threads`` threads."""
        return cls(Bundle.load(path, threads), sample=sample, seed=seed, relocalise=relocalise,
                   temperature=temperature, after_hit=after_hit)

    # ---------------------------------------------------------------------------------------- episodes
    def reset(self, goal: Any = None, start: Any = None, seed: int | None = None) -> None:
        """A new episode. ``goal``: a pose (x, y metres, θ degrees, as the task YAML writes it), a region name
        (any-goal bundles), or None: the task's goal. ``start``: the robot's pose (x, y, θ°) in the same frame,
        from which its pose is dead-reckoned (needed by bundles whose heads read the goal relative to the robot)."""
        task_goal = self.bundle.manifest.task.goal
        if isinstance(goal, str) and self.planner is None:
            raise ConfigError(f"a room goal ({goal!r}) needs a bundle exported from a run trained with --goals any")
        if goal is None:  # the goal the heads were trained on, as the env observes it (radians)
            goal = [float(v) for v in task_goal]
        elif not isinstance(goal, str):
            values = [float(v) for v in np.asarray(goal, dtype=np.float64).ravel()]
            if len(values) not in (2, 3) or not np.all(np.isfinite(values)):
                raise ConfigError(f"goal: expected (x, y[, θ degrees]) or a region name, got {goal!r}")
            goal = values[:2] + [float(np.deg2rad(values[2])) if len(values) > 2 else 0.0]
        self.goal = goal
        if self.planner is not None:
            self.planner.reset(1, goal)
        pose = np.full(3, np.nan)
        if start is not None:
            xyt = np.asarray(start, dtype=np.float64).ravel()
            if len(xyt) not in (2, 3):
                raise ConfigError(f"start: expected (x, y[, θ degrees]), got {start!r}")
            pose = np.array([xyt[0], xyt[1], np.deg2rad(xyt[2]) if len(xyt) > 2 else 0.0])
        self.rng = np.random.default_rng(self.seed if seed is None else int(seed))
        self.core.reset(1, pose[None])
        self.steps = 0

    @property
    def pose(self) -> np.ndarray:
        """The robot's (x, y metres, θ radians), dead-reckoned from ``start`` (NaN: not given)."""
        return self.core.pose[0]

    @property
    def hidden(self) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """Each head's LSTM state (h, c), (1, hidden) float32."""
        return self.core.hidden

    @property
    def current(self) -> int:
        """Index into ``region_names`` of the region acting now (−1 before the first step)."""
        return int(self.core.current[0])

    @property
    def raw(self) -> int:
        """The selector's last answer, before the vote."""
        return int(self.core.raw[0])

    @property
    def state(self) -> dict:
        """What to log each step: region acting, selector's answer, pose, plan, step count (plain Python)."""
        plan = self.planner.plan_of(0) if self.planner is not None else None
        return {"step": self.steps, "region": self.region_names[self.current] if self.current >= 0 else None,
                "selector": self.region_names[self.raw] if self.raw >= 0 else None,
                "pose": self.pose.tolist(), "plan": None if plan is None else list(plan.doors),
                "next_door": None if self.planner is None else int(self.planner.doors[0])}

    # ---------------------------------------------------------------------------------------- one step
    def act(self, frame: np.ndarray, odometry: Any = None, info: bool = False):
        """The next action (0 forward, 1 turn left, 2 turn right) from the (H, W, 3) uint8 camera ``frame``
        and ``odometry``, the displacement (dx forward, dy left metres, dθ radians) the wheels measured for the
        previous action (zeros after a blocked move; None: zeros). With ``info``: (action, dict) — the region
        voted, the selector's answer, the believed pose, the plan, the logits and value."""
        frame = np.asarray(frame)
        r = self.bundle.resolution
        if frame.shape != (r, r, 3) or frame.dtype != np.uint8:
            raise BundleError(f"frame: expected ({r}, {r}, 3) uint8, as the policy was trained for "
                              f"(manifest camera), got {frame.shape} {frame.dtype}")
        # no odometry: the pose stays, the heads read zeros, and nothing is masked (a blocked forward is not known)
        moved = None if odometry is None else np.asarray(odometry, dtype=np.float64).reshape(1, 3)
        goal = np.zeros((1, 3)) if self.planner is not None else np.asarray([self.goal])  # a planner tells its own
        logits, value = self.core.step(frame[None], goal, np.zeros(1, dtype=np.int64), moved)
        if self.sample:
            action = int(self.rng.choice(len(self.actions),
                                         p=_softmax(logits[0].astype(np.float64) / self.temperature)))
        else:
            action = int(np.argmax(logits[0]))
        self.steps += 1
        if not info:
            return action
        return action, {**self.state, "action": self.actions[action], "logits": logits[0].tolist(),
                        "value": float(value[0]), "goal_input": self.core.goal_inputs[0].tolist()}


class BundleBackend:
    """A bundle's ONNX graphs as the :class:`~distnav_runtime.core.Backend` of the step rule."""

    def __init__(self, bundle: Bundle):
        manifest = bundle.manifest
        self.bundle = bundle
        self.head_names = list(manifest.heads)
        self.region_names = list(manifest.region_names)
        self.hidden_dim = int(manifest.model.hidden_dim)
        self.num_actions = len(manifest.actions)
        self.robot_frame = manifest.model.goal_frame == "robot"

    def embed(self, images: np.ndarray) -> np.ndarray:
        return self.bundle.embed(images)

    def features(self, embedding: np.ndarray) -> np.ndarray:
        return embedding

    def rows(self, embedding: np.ndarray, index: np.ndarray) -> np.ndarray:
        return embedding[index]

    def select(self, embedding: np.ndarray, images: np.ndarray) -> np.ndarray:
        return self.bundle.select(embedding, images)

    def act(self, head: int, embedding: np.ndarray, goal: np.ndarray, last_action: np.ndarray | None,
            pose: np.ndarray, h: np.ndarray, c: np.ndarray):
        # The graph takes every input: a head that does not read the last action or the pose ignores it.
        inputs = {"embedding": embedding, "goal": goal.astype(np.float32),
                  "last_action": np.zeros((len(goal), 3), np.float32) if last_action is None else last_action,
                  "pose": np.nan_to_num(pose).astype(np.float32), "h": h, "c": c}
        logits, value, h, c = self.bundle.act(head, inputs)
        return logits, value, h, c
