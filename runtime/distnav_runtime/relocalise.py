"""Keeping bearings with the paper's own database: a dead-reckoned pose corrected by the views it resembles.

Under continuous motion (distnav.world.motion) the robot knows its pose only by integrating its odometry, and the
error grows with every command. Every pose of the scene already has an embedding (the database of paper Fig. 2,
``RUN/embeddings.h5``, built by ``distnav build-db`` for the selector). :class:`Relocaliser` uses it:

1. **Gate.** Only the database's views near the believed pose are candidates: within ``gate_metres`` of its
   position and ``gate_degrees`` of its heading. The odometry is trusted to within that much; a view that looks
   alike far away (a repeated office) cannot drag the pose there.
2. **Match.** The ``k`` candidates whose embeddings are the most like the current view's (cosine similarity).
3. **Agree, or keep the odometry.** Their positions' spread (the similarity-weighted standard deviation) must be
   under ``max_spread_metres``; otherwise the views disagree and the dead-reckoned pose is kept.
4. **Blend.** The pose moves ``weight`` of the way to the matches' similarity-weighted mean position; the heading
   the same way towards their circular mean, by ``heading_weight`` — 0 by default. The database's views lie on
   the lattice (four headings a cell, plus any off-grid ``--extra`` renders), so their headings are 90° apart:
   pulling a heading towards them drags a robot that has turned 10° off the lattice back onto it, and once its
   belief leaves the gate the matches go wrong (on a synthetic database over 500 steps of the ``robot`` model:
   median 2.7 m off with ``heading_weight`` 0.2, 0.14 m with 0; tests/test_relocalise.py). The heading is the
   wheels' to keep (they see every turn, distnav.world.motion); a database with views at every heading could
   correct it too.

Numpy only, as the rest of the runtime: the training stack's navigator and the robot's use the same rule.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class RelocaliseSettings:
    """How far the odometry is trusted and how much a match moves the pose (see the module docstring)."""

    gate_metres: float = 1.0
    gate_degrees: float = 60.0
    k: int = 8
    max_spread_metres: float = 0.4
    weight: float = 0.5
    heading_weight: float = 0.0
    temperature: float = 0.05
    """Softmax temperature over the candidates' cosine similarities (lower: the best match counts more)."""


class Relocaliser:
    """Corrects dead-reckoned poses from an embedding database (see the module docstring)."""

    def __init__(self, embeddings: np.ndarray, poses: np.ndarray, settings: RelocaliseSettings | None = None):
        embeddings = np.asarray(embeddings, dtype=np.float32)
        self.unit = embeddings / np.maximum(np.linalg.norm(embeddings, axis=1, keepdims=True), 1e-12)
        self.poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if len(self.unit) != len(self.poses) or len(self.poses) == 0:
            raise ValueError(f"a database needs as many poses as embeddings, at least one ({len(self.unit)} and "
                             f"{len(self.poses)})")
        self.settings = settings or RelocaliseSettings()

    def correct(self, embedding: np.ndarray, believed: np.ndarray) -> tuple[np.ndarray, bool]:
        """The pose ``believed`` (x, y, θ) corrected by the view whose ``embedding`` the robot sees now →
        (the pose, whether the matches agreed and moved it)."""
        s = self.settings
        believed = np.asarray(believed, dtype=np.float64)
        near = np.hypot(self.poses[:, 0] - believed[0], self.poses[:, 1] - believed[1]) <= s.gate_metres
        near &= np.abs(_wrap(self.poses[:, 2] - believed[2])) <= np.radians(s.gate_degrees)
        rows = np.flatnonzero(near)
        if len(rows) == 0:
            return believed.copy(), False
        e = np.asarray(embedding, dtype=np.float32).ravel()
        similarity = self.unit[rows] @ (e / max(float(np.linalg.norm(e)), 1e-12))
        top = np.argsort(-similarity)[: s.k]
        rows, similarity = rows[top], similarity[top].astype(np.float64)
        w = np.exp((similarity - similarity.max()) / s.temperature)
        w /= w.sum()
        xy = self.poses[rows, :2]
        mean = w @ xy
        spread = float(np.sqrt(w @ np.sum((xy - mean) ** 2, axis=1)))
        if spread > s.max_spread_metres:
            return believed.copy(), False
        out = believed.copy()
        out[:2] += s.weight * (mean - believed[:2])
        heading = np.arctan2(w @ np.sin(self.poses[rows, 2]), w @ np.cos(self.poses[rows, 2]))
        out[2] = float(np.mod(believed[2] + s.heading_weight * _wrap(heading - believed[2]), 2 * np.pi))
        return out, True


def relocalise_rows(relocaliser: Relocaliser, embeddings: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """(n, 3) believed poses, each corrected by the (n, D) embedding of the view its robot sees now; a row whose
    pose is not known (NaN: no start given) stays as it is. The step both navigators take after dead reckoning."""
    out = np.array(poses, dtype=np.float64)
    for i in np.flatnonzero(np.isfinite(out).all(axis=1)):
        out[i] = relocaliser.correct(embeddings[i], out[i])[0]
    return out


def _wrap(angle: np.ndarray | float) -> np.ndarray:
    """Angles → (−π, π]."""
    return np.pi - np.mod(np.pi - np.asarray(angle, dtype=np.float64), 2 * np.pi)
