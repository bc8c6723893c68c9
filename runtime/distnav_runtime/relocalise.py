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
   the same way towards their circular mean, by ``heading_weight`` — 0 by default over the lattice's views. Those lie on
   the lattice (four headings a cell, plus any off-grid ``--extra`` renders), so their headings are 90° apart:
   pulling a heading towards them drags a robot that has turned 10° off the lattice back onto it, and once its
   belief leaves the gate the matches go wrong (on a synthetic database over 500 steps of the ``robot`` model:
   median 2.7 m off with ``heading_weight`` 0.2, 0.14 m with 0; tests/test_relocalise.py). The heading is the
   wheels' to keep there (they see every turn, distnav.world.motion). A database with views at many headings
   corrects it too: the denser views (distnav.world.views: positions ≤ 0.2 m apart, 16 headings 22.5° apart) do,
   and a database of them gets :data:`DENSE_SETTINGS` by default (:func:`settings_for`), which pulls it.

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


DENSE_SETTINGS = RelocaliseSettings(max_spread_metres=0.2, heading_weight=0.1, temperature=0.02)
"""The default over a database of the denser views: sharper weights over the matches, a tighter spread, and the
heading pulled a tenth of the way. Picked on Task 3 from 32 settings by the median error over the last fifth of
one set of walks (the robot model at × 1, experiments/results/relocalisation/task3-robot-dense-sweep2.json), then
measured on other walks with two runs' databases (task3-robot-dense-confirm-s1.json, -s2.json)."""


def settings_for(poses: np.ndarray) -> RelocaliseSettings:
    """The default settings for a database with these (n, 3) poses: :data:`DENSE_SETTINGS` where every view's
    heading lies on the denser views' 22.5° steps and some off the lattice's 90°, else :class:`RelocaliseSettings`'
    (a lattice database, with or without off-grid renders at random headings)."""
    degrees = np.degrees(np.asarray(poses, dtype=np.float64).reshape(-1, 3)[:, 2])

    def on(step: float) -> np.ndarray:
        r = np.mod(degrees, step)
        return (r < 1e-2) | (step - r < 1e-2)

    return DENSE_SETTINGS if len(degrees) and on(22.5).all() and not on(90.0).all() else RelocaliseSettings()


class Relocaliser:
    """Corrects dead-reckoned poses from an embedding database (see the module docstring)."""

    def __init__(self, embeddings: np.ndarray, poses: np.ndarray, settings: RelocaliseSettings | None = None):
        embeddings = np.asarray(embeddings, dtype=np.float32)
        self.unit = embeddings / np.maximum(np.linalg.norm(embeddings, axis=1, keepdims=True), 1e-12)
        self.poses = np.asarray(poses, dtype=np.float64).reshape(-1, 3)
        if len(self.unit) != len(self.poses) or len(self.poses) == 0:
            raise ValueError(f"a database needs as many poses as embeddings, at least one ({len(self.unit)} and "
                             f"{len(self.poses)})")
        self.settings = settings or settings_for(self.poses)
        # The gate's candidates without a scan of every row: the rows bucketed by position in squares of the
        # gate's radius, so a pose's candidates lie in the 3 × 3 squares around it (a dense database has ~200,000).
        self._size = max(float(self.settings.gate_metres), 1e-6)
        keys = np.floor(self.poses[:, :2] / self._size).astype(np.int64)
        order = np.lexsort((keys[:, 1], keys[:, 0]))
        self._order = order
        self._buckets: dict[tuple[int, int], tuple[int, int]] = {}
        sorted_keys = keys[order]
        edges = np.flatnonzero(np.any(np.diff(sorted_keys, axis=0) != 0, axis=1)) + 1
        for first, last in zip(np.r_[0, edges], np.r_[edges, len(order)]):
            self._buckets[(int(sorted_keys[first, 0]), int(sorted_keys[first, 1]))] = (int(first), int(last))

    def candidates(self, believed: np.ndarray) -> np.ndarray:
        """The rows within the gate of ``believed`` (x, y, θ), in row order."""
        s = self.settings
        if not np.isfinite(believed).all():  # a pose not known: nothing is near it
            return np.zeros(0, dtype=np.int64)
        i, j = (int(v) for v in np.floor(np.asarray(believed[:2], dtype=np.float64) / self._size))
        spans = [self._buckets.get((i + di, j + dj)) for di in (-1, 0, 1) for dj in (-1, 0, 1)]
        picked = [self._order[a:b] for a, b in (span for span in spans if span is not None)]
        if not picked:
            return np.zeros(0, dtype=np.int64)
        rows = np.sort(np.concatenate(picked))
        poses = self.poses[rows]
        near = np.hypot(poses[:, 0] - believed[0], poses[:, 1] - believed[1]) <= s.gate_metres
        near &= np.abs(_wrap(poses[:, 2] - believed[2])) <= np.radians(s.gate_degrees)
        return rows[near]

    def correct(self, embedding: np.ndarray, believed: np.ndarray) -> tuple[np.ndarray, bool]:
        """The pose ``believed`` (x, y, θ) corrected by the view whose ``embedding`` the robot sees now →
        (the pose, whether the matches agreed and moved it)."""
        s = self.settings
        believed = np.asarray(believed, dtype=np.float64)
        rows = self.candidates(believed)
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
