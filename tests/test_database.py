"""The embedding database: shapes, labels, off-grid views, attributes, and refusing the wrong file."""

import json

import h5py
import numpy as np
import pytest
import torch

from distnav.errors import DistnavError
from distnav.model import ModelConfig, RegionModels
from distnav.nav.database import DB_FORMAT, build_database, encoder_digest, load_database, model_embed_fn
from distnav.runs import task_hash
from distnav.world.world import World
from scenes import two_rooms, write_task


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return World.load(write_task(tmp_path_factory.mktemp("db"), two_rooms(table=True)))


@pytest.fixture(scope="module")
def models(world):
    torch.manual_seed(0)
    return RegionModels(ModelConfig(resolution=32), world.region_names)


@pytest.fixture(scope="module")
def built(world, models, tmp_path_factory):
    path = tmp_path_factory.mktemp("db-out") / "embeddings.h5"
    db = build_database(world, model_embed_fn(models), path, extra=20, seed=5, batch_size=64, progress=False,
                        encoder_checkpoint="runs/x/checkpoint.pt", encoder_sha256=encoder_digest(models.encoder))
    return db, path


def test_shapes_and_labels(world, built):
    db, path = built
    n = world.num_poses
    assert db.embeddings.shape == (n + 20, 256) and db.embeddings.dtype == np.float32
    assert np.array_equal(db.pose_index[:n], np.arange(n)) and (db.pose_index[n:] == -1).all()
    # The cached rows are the observation cache's poses in order, labelled by the world's regions.
    assert np.array_equal(db.regions[:n], world.pose_region)
    assert np.allclose(db.poses[:n], world.poses_xyt, atol=1e-6)
    assert np.array_equal(db.cells[:n], np.arange(n) // world.grid.num_headings)
    assert set(np.unique(db.regions)) == {0, 1}


def test_embeddings_are_the_encoders_output(world, models, built):
    db, _ = built
    images = np.array(world.open_cache().images[[0, 7, 100]])
    with torch.no_grad():
        expected = models.embed(images).numpy()
    assert np.allclose(db.embeddings[[0, 7, 100]], expected, atol=1e-5)


def test_extra_views_are_off_grid_free_and_labelled_by_their_nearest_cell(world, built):
    db, _ = built
    extra = db.is_extra
    xy, theta = db.poses[extra, :2].astype(np.float64), db.poses[extra, 2]
    assert np.asarray(world.grid.point_is_free(xy)).all()
    lattice = world.grid.positions[db.cells[extra]]
    assert (np.abs(xy - lattice) <= world.grid.step * 0.75).all()
    assert (np.linalg.norm(xy - lattice, axis=1) > 1e-3).any()  # not on the lattice
    assert ((theta >= 0) & (theta < 2 * np.pi)).all() and np.unique(np.round(theta, 3)).size > 4
    assert np.array_equal(db.regions[extra], world.cell_region[db.cells[extra]])


def test_attributes_and_file_layout(world, models, built):
    db, path = built
    with h5py.File(path) as f:
        assert set(f) == {"embeddings", "regions", "poses", "cells", "pose_index"}
        attrs = dict(f.attrs)
    assert attrs["format"] == DB_FORMAT
    assert json.loads(attrs["region_names"]) == ["room_a", "room_b"]
    assert attrs["scene_hash"] == task_hash(world)
    assert attrs["encoder_checkpoint"] == "runs/x/checkpoint.pt"
    assert attrs["encoder_sha256"] == encoder_digest(models.encoder)
    assert attrs["extra"] == 20 and attrs["seed"] == 5 and attrs["task"] == "tiny"
    assert not list(path.parent.glob(".*"))  # written atomically: no temporary file left


def test_load_roundtrip_and_refusals(world, models, built, tmp_path):
    db, path = built
    loaded = load_database(path, scene_hash=task_hash(world), encoder_sha256=encoder_digest(models.encoder))
    assert np.array_equal(loaded.embeddings, db.embeddings) and loaded.region_names == db.region_names
    with pytest.raises(DistnavError, match="another scene"):
        load_database(path, scene_hash="0123456789abcdef")
    other = RegionModels(ModelConfig(resolution=32), world.region_names)  # fresh weights: another encoder
    with pytest.raises(DistnavError, match="another encoder"):
        load_database(path, encoder_sha256=encoder_digest(other.encoder))
    with pytest.raises(DistnavError, match="no embedding database"):
        load_database(tmp_path / "missing.h5")
    (tmp_path / "text.h5").write_text("hello")
    with pytest.raises(DistnavError, match="text.h5: unreadable"):
        load_database(tmp_path / "text.h5")
    with h5py.File(tmp_path / "foreign.h5", "w") as f:
        f["data"] = np.zeros(3)
    with pytest.raises(DistnavError, match="foreign.h5: not a distnav embedding database"):
        load_database(tmp_path / "foreign.h5")


def test_same_seed_same_database(world, models, built, tmp_path):
    db, _ = built
    again = build_database(world, model_embed_fn(models), tmp_path / "again.h5", extra=20, seed=5, progress=False)
    assert np.array_equal(again.poses, db.poses) and np.allclose(again.embeddings, db.embeddings, atol=1e-5)
