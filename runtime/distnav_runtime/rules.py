"""The per-step rules both navigators follow — the training stack's (distnav.nav.navigator) and the robot
side's (distnav_runtime.navigator) — so that they choose alike: the region vote and the dead reckoning."""

from __future__ import annotations

import numpy as np

SWITCH_RULES = ("reset", "keep")
"""What a region head's LSTM state does when a navigator switches to it: ``RESET`` (the default, the paper's:
every head keeps its own state, and a head switched into starts from a zero one) or ``KEEP`` (it goes on from its
own last state). The one place the names are spelled; both navigators, the bundle and the CLI read them here."""
RESET, KEEP = SWITCH_RULES


def majority_recent(history: np.ndarray, count: np.ndarray, num_regions: int) -> np.ndarray:
    """Smoothed choice per row: the most frequent of the last ``count[i]`` entries of ``history[i]``.

    history: (B, k) int ring of the newest answers, newest in column 0; count: (B,) valid entries.
    Ties go to the tied region answered most recently. Returns (B,) int64.
    """
    B, k = history.shape
    valid = np.arange(k)[None, :] < count[:, None]
    votes = np.zeros((B, num_regions))
    np.add.at(votes, (np.repeat(np.arange(B), k)[valid.ravel()], history[valid]), 1.0)
    # Break ties by recency: a tiny bonus for each region's most recent (smallest) column.
    recency = np.full((B, num_regions), k, dtype=np.float64)
    for col in range(k - 1, -1, -1):
        rows = np.flatnonzero(valid[:, col])
        recency[rows, history[rows, col]] = col
    return np.argmax(votes - recency / (k + 1.0), axis=1)


def dead_reckon(pose: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """(n, 3) poses (x, y metres, θ radians) moved by the (n, 3) displacements their last actions made
    (x_r forward, y_r left, θ_r: the odometry) → the new (n, 3) poses, θ in [−π, π)."""
    pose = np.array(pose, dtype=np.float64)
    moved = np.asarray(moved, dtype=np.float64).reshape(pose.shape)
    cos, sin = np.cos(pose[:, 2]), np.sin(pose[:, 2])
    pose[:, 0] += cos * moved[:, 0] - sin * moved[:, 1]
    pose[:, 1] += sin * moved[:, 0] + cos * moved[:, 1]
    pose[:, 2] = np.mod(pose[:, 2] + moved[:, 2] + np.pi, 2 * np.pi) - np.pi
    return pose


AFTER_HIT = ("any", "turn")
"""What a head may choose after a forward that moved it nowhere: ``ANY`` (the paper: forward again too) or ``TURN``
(forward masked). The one place the names are spelled; the trainer's option, both navigators and the bundle read
them here."""
ANY, TURN = AFTER_HIT
FORWARD = 0
"""The forward action's index (0 forward, 1 turn left, 2 turn right: every bundle's ``actions``)."""
STUCK_METRES = 0.01
"""A displacement shorter than this (metres, in x and in y) made no move: a forward that met an obstacle."""
STUCK_RADIANS = 0.017
"""… and a heading change smaller than this (radians, about 1°) made no turn."""
MASKED_LOGIT = -1e8
"""What a masked action's logit becomes: its probability is 0 in float32, its log-probability finite (as
Stable-Baselines3-contrib's MaskablePPO masks), so an entropy or a KL over the policy stays a number."""


def blocked_forward(moved: np.ndarray, stepped: np.ndarray) -> np.ndarray:
    """(n,) bool: the robots whose last action moved them nowhere — the (n, 3) displacements (x_r forward, y_r
    left, θ_r; the odometry) within :data:`STUCK_METRES` and :data:`STUCK_RADIANS` of zero, after at least one
    action (``stepped``: a reset reads zeros too). Only a forward that met an obstacle does that (a turn always
    turns); with no sliding along walls, the same forward from there would meet it again."""
    moved = np.abs(np.asarray(moved, dtype=np.float64).reshape(-1, 3))
    still = (moved[:, 0] < STUCK_METRES) & (moved[:, 1] < STUCK_METRES) & (moved[:, 2] < STUCK_RADIANS)
    return still & np.asarray(stepped, dtype=bool)
