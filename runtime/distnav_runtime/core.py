"""The navigator's step rule, written once: both navigators — the training stack's (distnav.nav.navigator, over
the torch models) and the robot side's (distnav_runtime.navigator, over an ONNX bundle) — step through
:class:`NavigatorCore`, each over a :class:`Backend` that embeds, selects and acts.

One step of ``B`` robots (the rows asked for):

1. the backend embeds their camera frames;
2. each robot's believed pose moves by its odometry (:func:`~distnav_runtime.rules.dead_reckon`) and, with a
   relocaliser, is corrected from the embedding (:func:`~distnav_runtime.relocalise.relocalise_rows`);
3. the selector answers a region; the region acted in is the most frequent of its last ``smooth_k`` answers
   (:func:`~distnav_runtime.rules.majority_recent`);
4. an any-goal planner tells each head the next door of the plan to the goal's region (else: the goal);
5. each region's head acts on its rows, from a zero LSTM state where the robot just entered its region
   (``switch_rule`` 'reset') or from its own last state ('keep');
6. with ``mask_blocked``, a robot whose last action moved it nowhere (a forward that met an obstacle,
   :func:`~distnav_runtime.rules.blocked_forward`: the odometry reads zeros) cannot choose forward again (its
   logit is :data:`~distnav_runtime.rules.MASKED_LOGIT`): with no sliding along walls it would meet the obstacle
   again, and on the lattice nothing would change but the count of hits.

The core keeps the state (poses, votes, each head's LSTM state as numpy arrays) and returns the acting heads'
logits and values; choosing the action from them (sampled or the most likely) is the caller's, whose random
generator it is.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from distnav_runtime.errors import ConfigError
from distnav_runtime.relocalise import Relocaliser, relocalise_rows
from distnav_runtime.rules import (FORWARD, MASKED_LOGIT, RESET, SWITCH_RULES, blocked_forward, dead_reckon,
                                   majority_recent)


class Backend(Protocol):
    """What a navigator's models do for the core: the torch models (distnav.nav.navigator.TorchBackend) or an
    ONNX bundle (distnav_runtime.navigator.BundleBackend)."""

    head_names: list[str]
    """The heads, in the order :meth:`act`'s ``head`` indexes."""
    region_names: list[str]
    """The regions the selector answers (indices into this list); one per head without a selector."""
    hidden_dim: int
    num_actions: int
    robot_frame: bool
    """Whether the heads read their goal relative to the robot (and so need its pose)."""

    def embed(self, images: np.ndarray) -> Any:
        """(n, H, W, 3) uint8 frames → their embeddings, in the backend's own type."""

    def features(self, embedding: Any) -> np.ndarray:
        """Embeddings → (n, E) float32 numpy (what the relocaliser compares)."""

    def rows(self, embedding: Any, index: np.ndarray) -> Any:
        """The embeddings of the rows ``index``."""

    def select(self, embedding: Any, images: np.ndarray) -> np.ndarray | None:
        """(n,) indices into ``region_names``; None without a selector."""

    def act(self, head: int, embedding: Any, goal: np.ndarray, last_action: np.ndarray | None, pose: np.ndarray,
            h: np.ndarray, c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Head ``head`` on (m, 3) float32 goal inputs, last actions (None: not given) and poses (NaN where
        unknown), from LSTM state (m, hidden) float32 ``h``, ``c`` → (m, A) logits, (m,) values, new ``h``, ``c``."""


class NavigatorCore:
    """The step rule and the state of ``batch`` robots over one :class:`Backend` (see the module docstring)."""

    def __init__(self, backend: Backend, *, smooth_k: int, switch_rule: str, planner: Any = None,
                 relocaliser: Relocaliser | None = None, mask_blocked: bool = False):
        if switch_rule not in SWITCH_RULES:
            raise ConfigError(f"switch rule {switch_rule!r} is not one of {', '.join(SWITCH_RULES)}")
        if int(smooth_k) < 1:
            raise ConfigError(f"smooth_k must be at least 1, got {smooth_k}")
        missing = [n for n in backend.region_names if n not in backend.head_names]
        if missing:
            raise ConfigError(f"the selector chooses regions without a model: {', '.join(missing)} "
                              f"(models: {', '.join(backend.head_names)})")
        self.backend = backend
        self.smooth_k, self.switch_rule = int(smooth_k), switch_rule
        self.planner, self.relocaliser = planner, relocaliser
        self.mask_blocked = bool(mask_blocked)
        self.head_of = [list(backend.head_names).index(n) for n in backend.region_names]
        """Index into head_names of each region's head."""
        self.reset(1)

    def reset(self, batch: int, start: np.ndarray | None = None) -> None:
        """``batch`` new episodes: no region selected, every head's LSTM state zero; ``start`` the (batch, 3)
        poses (x, y metres, θ radians) dead reckoning starts from (None or NaN rows: not known)."""
        self.batch = int(batch)
        self.pose = np.full((self.batch, 3), np.nan) if start is None else np.array(start, dtype=np.float64)
        """(B, 3) each robot's believed pose (x, y metres, θ radians; NaN: not known)."""
        zeros = np.zeros((self.batch, self.backend.hidden_dim), dtype=np.float32)
        self.hidden = {name: (zeros.copy(), zeros.copy()) for name in self.backend.head_names}
        """Each head's LSTM state (h, c), (B, hidden) float32."""
        self.current = np.full(self.batch, -1, dtype=np.int64)
        """(B,) index into region_names of the region acting now (−1 before the first step)."""
        self.raw = np.full(self.batch, -1, dtype=np.int64)
        """(B,) the selector's last answer, before the vote."""
        self.goal_inputs = np.zeros((self.batch, 3), dtype=np.float32)
        """(B, 3) the goal each robot's head was last told (the plan's next door, or the goal)."""
        self._history = np.zeros((self.batch, self.smooth_k), dtype=np.int64)
        self._count = np.zeros(self.batch, dtype=np.int64)
        self.stepped = np.zeros(self.batch, dtype=bool)
        """(B,) whether each robot has acted since its reset (its odometry reads a real move, or a blocked one)."""
        self.blocked = np.zeros(self.batch, dtype=bool)
        """(B,) whether each robot's forward was masked at its last step (``mask_blocked``)."""

    def step(self, images: np.ndarray, goals: np.ndarray, rows: np.ndarray,
             last_actions: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """One step of the robots ``rows`` from their (n, H, W, 3) uint8 ``images``, (n, 3) observed goals and
        (n, 3) odometry of their last actions (None: not given; the pose then stays, and nothing is masked) → the
        acting heads' (n, A) logits and (n,) values."""
        backend = self.backend
        rows = np.asarray(rows, dtype=np.int64)
        embedding = backend.embed(images)
        if last_actions is not None:
            self.pose[rows] = dead_reckon(self.pose[rows], np.asarray(last_actions, dtype=np.float64))
        if self.relocaliser is not None:
            self.pose[rows] = relocalise_rows(self.relocaliser, backend.features(embedding), self.pose[rows])
        if backend.robot_frame and np.isnan(self.pose[rows]).any():
            raise ConfigError("these heads read their goal relative to the robot: give the start pose "
                              "(reset(start=...))")
        raw = backend.select(embedding, images)
        raw = np.zeros(len(rows), dtype=np.int64) if raw is None else np.asarray(raw, dtype=np.int64)
        self.raw[rows] = raw
        chosen = self._vote(rows, raw)
        previous = self.current[rows]
        self.current[rows] = chosen
        told = np.asarray(goals, dtype=np.float32).reshape(len(rows), 3)
        if self.planner is not None:  # any goal: each head is told the plan's next door, or the goal
            told = self.planner.head_goals(rows, told, [backend.region_names[c] for c in chosen])
        self.goal_inputs[rows] = told
        last = None if last_actions is None else np.asarray(last_actions, dtype=np.float32).reshape(len(rows), 3)
        logits = np.zeros((len(rows), backend.num_actions), dtype=np.float32)
        values = np.zeros(len(rows), dtype=np.float32)
        for region in np.unique(chosen):
            head = self.head_of[region]
            h, c = self.hidden[backend.head_names[head]]
            here = np.flatnonzero(chosen == region)
            robots = rows[here]
            if self.switch_rule == RESET:
                entering = robots[previous[here] != region]
                h[entering] = 0.0
                c[entering] = 0.0
            out, value, h[robots], c[robots] = backend.act(
                head, backend.rows(embedding, here), told[here], None if last is None else last[here],
                self.pose[robots].astype(np.float32), h[robots], c[robots])
            logits[here], values[here] = out, value
        blocked = np.zeros(len(rows), dtype=bool)
        if self.mask_blocked and last is not None:
            blocked = blocked_forward(last, self.stepped[rows])
            logits[blocked, FORWARD] = MASKED_LOGIT
        self.blocked[rows] = blocked
        self.stepped[rows] = True
        return logits, values

    def _vote(self, rows: np.ndarray, raw: np.ndarray) -> np.ndarray:
        if self.smooth_k == 1:
            return raw
        history = self._history[rows]
        history[:, 1:] = history[:, :-1].copy()
        history[:, 0] = raw
        self._history[rows] = history
        self._count[rows] = np.minimum(self._count[rows] + 1, self.smooth_k)
        return majority_recent(history, self._count[rows], len(self.backend.region_names))
