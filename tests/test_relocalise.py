"""Re-localisation (distnav_runtime.relocalise): the database's nearest views correct a dead-reckoned pose.

The database here is synthetic on purpose: each view's embedding is a smooth random-feature function of its pose
(nearby poses, alike embeddings; a kernel of about 0.3 m), so what is tested is the rule — gate, match, agree,
blend — and not an encoder. experiments/relocalisation.py measures it with a trained run's own database."""

from __future__ import annotations

import math

import numpy as np
import pytest

from distnav.world.grid import build_grid
from distnav.world.motion import Motion, dead_reckon
from distnav_runtime.relocalise import Relocaliser, RelocaliseSettings
from scenes import two_rooms

rng = np.random.default_rng(0)
W = rng.normal(0.0, 1.0 / 0.3, size=(4, 256))
W[2:] *= 0.3 / 0.6  # heading features: a wider kernel (a radian is not a metre)
B = rng.uniform(0, 2 * np.pi, 256)


def view(pose) -> np.ndarray:
    x, y, theta = np.asarray(pose, dtype=np.float64).reshape(-1, 3).T
    return np.cos(np.stack([x, y, np.cos(theta), np.sin(theta)], 1) @ W + B).astype(np.float32)


@pytest.fixture(scope="module")
def grid():
    return build_grid(two_rooms(door_width=0.9), (0.6, 1.4), 0.4, 0.2, 1.4, 4, 0.0)


@pytest.fixture(scope="module")
def relocaliser(grid):
    poses = grid.pose_xyt(np.arange(grid.num_poses))
    return Relocaliser(view(poses), poses)


def test_a_pose_displaced_on_purpose_comes_back(relocaliser):
    truth = np.array([1.4, 1.8, math.pi / 2])
    believed = truth + np.array([0.5, -0.4, math.radians(5)])
    for _ in range(6):
        believed, moved = relocaliser.correct(view(truth)[0], believed)
        assert moved
    assert math.hypot(*(believed[:2] - truth[:2])) < 0.2
    assert believed[2] == pytest.approx(truth[2] + math.radians(5))  # the heading is the wheels' (heading_weight 0)
    turned = Relocaliser(relocaliser.unit, relocaliser.poses, RelocaliseSettings(heading_weight=0.5))
    out, _ = turned.correct(view(truth)[0], truth + np.array([0.0, 0.0, math.radians(20)]))
    assert abs(out[2] - truth[2]) < math.radians(20)  # with a heading weight, towards the matches' headings


def test_outside_the_gate_or_when_matches_disagree_the_odometry_is_kept(grid):
    poses = grid.pose_xyt(np.arange(grid.num_poses))
    strict = Relocaliser(view(poses), poses, RelocaliseSettings(gate_metres=0.3))
    believed = np.array([5.0, 1.4, 0.0])  # 3.6 m from the view's true pose: nothing near looks like it
    out, moved = strict.correct(view([1.4, 1.4, 0.0])[0], believed)
    assert moved and math.hypot(*(out[:2] - believed[:2])) <= 0.3  # the gate bounds how far a match can pull
    uniform = Relocaliser(np.ones((len(poses), 8)), poses, RelocaliseSettings(max_spread_metres=0.1))
    out, moved = uniform.correct(np.ones(8), np.array([1.4, 1.4, 0.0]))  # every view alike: no agreement
    assert not moved and np.array_equal(out, [1.4, 1.4, 0.0])
    far = Relocaliser(view(poses), poses, RelocaliseSettings(gate_metres=0.1))
    out, moved = far.correct(view([1.4, 1.4, 0.0])[0], np.array([1.55, 1.55, 0.0]))
    assert not moved  # no database view within 0.1 m of the belief


def test_over_a_long_noisy_walk_relocalising_beats_dead_reckoning(grid, relocaliser):
    motion, walk = Motion(grid, 0.4, 90.0, "robot"), np.random.default_rng(5)
    truth = reckoned = corrected = (0.6, 1.4, 0.0)
    dr, rl = [], []
    for _ in range(500):
        step = motion.move(truth, int(walk.choice(3, p=[0.6, 0.2, 0.2])), walk)
        truth = step.pose
        reckoned = dead_reckon(reckoned, step.odometry)
        corrected, _ = relocaliser.correct(view(truth)[0], np.array(dead_reckon(corrected, step.odometry)))
        corrected = tuple(corrected)
        dr.append(math.hypot(reckoned[0] - truth[0], reckoned[1] - truth[1]))
        rl.append(math.hypot(corrected[0] - truth[0], corrected[1] - truth[1]))
    assert np.median(rl[-200:]) < 0.2 < np.median(dr[-200:])


def test_the_gates_buckets_find_exactly_the_rows_a_scan_of_every_row_finds():
    rng = np.random.default_rng(5)
    poses = np.column_stack([rng.uniform(-7, 7, (3000, 2)), rng.uniform(0, 2 * np.pi, 3000)])
    poses[:40, :2] = np.round(poses[:40, :2])  # on the buckets' edges too
    relocaliser = Relocaliser(rng.normal(size=(3000, 8)), poses)
    s = relocaliser.settings
    for believed in [*np.column_stack([rng.uniform(-8, 8, (200, 2)), rng.uniform(-4, 8, 200)]), (1.0, 2.0, 0.0)]:
        believed = np.asarray(believed, dtype=np.float64)
        scan = np.hypot(poses[:, 0] - believed[0], poses[:, 1] - believed[1]) <= s.gate_metres
        scan &= np.abs(np.pi - np.mod(np.pi - (poses[:, 2] - believed[2]), 2 * np.pi)) <= np.radians(s.gate_degrees)
        assert np.array_equal(relocaliser.candidates(believed), np.flatnonzero(scan))
    assert len(relocaliser.candidates(np.array([np.nan, 0.0, 0.0]))) == 0


def test_a_database_of_the_denser_views_gets_their_settings_unless_told_otherwise():
    from distnav_runtime.relocalise import DENSE_SETTINGS, settings_for

    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 5, size=(64, 2))
    lattice = np.c_[np.repeat(xy, 4, axis=0), np.tile(np.radians([0.0, 90.0, 180.0, 270.0]), 64)]
    dense = np.c_[np.repeat(xy, 16, axis=0), np.tile(np.radians(np.arange(16) * 22.5), 64)]
    with_extra = np.r_[lattice, np.c_[xy[:8], rng.uniform(0, 2 * np.pi, 8)]]  # build-db --extra: random headings
    assert settings_for(dense) == DENSE_SETTINGS and DENSE_SETTINGS.heading_weight > 0
    assert settings_for(lattice) == RelocaliseSettings() == settings_for(with_extra)
    assert settings_for(dense.astype(np.float32)) == DENSE_SETTINGS  # as an h5 file stores them
    embeddings = rng.normal(size=(len(dense), 8))
    assert Relocaliser(embeddings, dense).settings == DENSE_SETTINGS
    assert Relocaliser(embeddings, dense, RelocaliseSettings()).settings == RelocaliseSettings()
