"""The model selector: kNN (cosine) and the MLP, the held-out split by cell, scores, files."""

import numpy as np
import pytest
import torch

from distnav.errors import DistnavError
from distnav.model import ModelConfig, RegionModels
from distnav.nav.database import build_database, model_embed_fn
from distnav.nav.selector import (
    KNNSelector,
    MLPSelector,
    confusion_matrix,
    fit_selector,
    holdout_cells,
    load_selector,
    precision_recall,
    save_selector,
)
from distnav.runs import encoder_digest
from distnav.world.world import World
from scenes import distinct_rooms, write_task


def clusters(n_per=60, dim=16, regions=3, seed=0, spread=0.3):
    rng = np.random.default_rng(seed)
    centres = rng.normal(size=(regions, dim)) * 3
    x = np.concatenate([centres[k] + spread * rng.normal(size=(n_per, dim)) for k in range(regions)])
    y = np.repeat(np.arange(regions), n_per)
    cells = np.arange(len(y)) // 4  # four "headings" per cell
    return x.astype(np.float32), y, cells


def test_confusion_precision_recall_by_hand():
    true = np.array([0, 0, 0, 1, 1, 2])
    pred = np.array([0, 0, 1, 1, 1, 1])
    conf = confusion_matrix(true, pred, 3)
    assert conf.tolist() == [[2, 1, 0], [0, 2, 0], [0, 1, 0]]
    precision, recall = precision_recall(conf)
    assert precision[:2] == pytest.approx([1.0, 0.5]) and np.isnan(precision[2])
    assert recall == pytest.approx([2 / 3, 1.0, 0.0])


def test_holdout_keeps_every_heading_of_a_cell_together():
    cells = np.repeat(np.arange(50), 4)
    held = holdout_cells(cells, 0.2, seed=1)
    assert held.sum() == 40
    for c in range(50):
        assert len(set(held[cells == c])) == 1
    assert not np.array_equal(held, holdout_cells(cells, 0.2, seed=2))
    with pytest.raises(DistnavError):
        holdout_cells(cells, 1.0, 0)


@pytest.mark.parametrize("cls", [KNNSelector, MLPSelector])
def test_both_kinds_separate_clusters(cls):
    x, y, cells = clusters()
    held = holdout_cells(cells, 0.25, 0)
    sel = cls(["a", "b", "c"]).fit(x[~held], y[~held])
    assert (sel.predict(x[held]) == y[held]).mean() >= 0.95
    from_tensor = sel.predict(torch.from_numpy(x[:3]))  # tensors work too, with the same answers
    assert from_tensor.dtype == np.int64 and np.array_equal(from_tensor, sel.predict(x[:3]))


def test_knn_votes_by_cosine_similarity_not_distance():
    sel = KNNSelector(["near", "far"], k=1).fit(np.array([[1.0, 0.0], [0.0, 1.0]]), np.array([0, 1]))
    # [10, 1] is far from [1, 0] in Euclidean distance but points almost the same way.
    assert sel.predict(np.array([[10.0, 1.0], [0.1, 2.0]])).tolist() == [0, 1]


def test_fit_selector_keeps_the_more_accurate_and_refits_on_everything():
    # Two regions whose embeddings point the same way and differ only in length: the cosine kNN cannot
    # tell them apart, the MLP (it standardises its input) can. The MLP must be kept.
    rng = np.random.default_rng(0)
    direction = rng.normal(size=16)
    length = np.concatenate([rng.uniform(1, 2, 120), rng.uniform(4, 5, 120)])
    x = (length[:, None] * direction / np.linalg.norm(direction) + 0.01 * rng.normal(size=(240, 16)))
    x, y, cells = x.astype(np.float32), np.repeat([0, 1], 120), np.arange(240) // 4
    report = fit_selector(x, y, cells, ["near", "far"], seed=0)
    assert set(report.scores) == {"knn", "mlp"}
    assert report.scores["mlp"].accuracy == 1.0 and report.scores["knn"].accuracy < 0.8, report.format()
    assert report.best == "mlp" and report.selector.kind == "mlp"
    assert report.train_size + report.holdout_size == len(y) and report.holdout_size > 0
    assert (report.selector.predict(x) == y).all()
    text = report.format()
    assert "confusion matrix" in text and "precision" in text and "(kept)" in text
    # Well-separated clusters: both kinds score 100 %, and the tie goes to the first kind given.
    x, y, cells = clusters()
    for kinds in (("knn", "mlp"), ("mlp", "knn")):
        report = fit_selector(x, y, cells, ["a", "b", "c"], kinds=kinds, seed=0)
        assert report.scores["knn"].accuracy == report.scores["mlp"].accuracy == 1.0
        assert report.best == kinds[0] and report.selector.kind == kinds[0]
    # The kept kNN is refit on every entry, the held-out ones included.
    knn = fit_selector(x, y, cells, ["a", "b", "c"], seed=0)
    assert knn.best == "knn" and len(knn.selector.bank) == len(y) > knn.train_size


def test_a_refit_that_labels_its_own_views_badly_is_refit_with_the_next_seed(monkeypatch):
    """The kept kind's refit on the whole database is scored on it; one that labels its own views more than
    REFIT_TOLERANCE worse than its held-out fit labelled unseen ones (a CNN fine-tune that ended on a loss spike
    did: 75 % of its training views, against 96.5 % held out) is refit with the next seed, and the report names
    the refit kept."""
    import distnav.nav.selector.fitting as fitting

    class Spoilt(MLPSelector):  # the MLP, except that a fit on everything with seed 0 learns shuffled labels
        def fit(self, embeddings, labels):
            labels = np.asarray(labels)
            if self.seed == 0 and len(labels) == total:
                labels = np.random.default_rng(0).permutation(labels)
            return super().fit(embeddings, labels)

    real = fitting.make_selector
    monkeypatch.setattr(fitting, "make_selector",
                        lambda kind, names, seed=0, models=None: Spoilt(names, seed=seed) if kind == "mlp"
                        else real(kind, names, seed, models))
    x, y, cells = clusters()
    total = len(y)
    report = fit_selector(x, y, cells, ["a", "b", "c"], kinds=("mlp",), seed=0)
    assert report.scores["mlp"].accuracy == 1.0
    assert report.refit_seed == 1 and report.refit_accuracy == 1.0, report.format()
    assert (report.selector.predict(x) == y).all()
    assert report.to_dict()["refit_seed"] == 1 and "(seed 1): accuracy 1.000" in report.format()
    # A refit as good as its held-out fit is kept at once.
    monkeypatch.setattr(fitting, "make_selector", real)
    plain = fit_selector(x, y, cells, ["a", "b", "c"], kinds=("mlp",), seed=0)
    assert plain.refit_seed == 0 and plain.refit_accuracy == 1.0


def test_selector_file_roundtrip_and_refusals(tmp_path):
    x, y, cells = clusters()
    report = fit_selector(x, y, cells, ["a", "b", "c"], kinds=("mlp",))
    path = save_selector(tmp_path / "selector.pt", report, {"scene_hash": "s1", "encoder_sha256": "e1"})
    loaded = load_selector(path, scene_hash="s1", encoder_sha256="e1")
    assert loaded.kind == "mlp" and loaded.region_names == ["a", "b", "c"]
    assert np.array_equal(loaded.predict(x), report.selector.predict(x))
    assert loaded.report["best"] == "mlp"
    with pytest.raises(DistnavError, match="another scene"):
        load_selector(path, scene_hash="other")
    with pytest.raises(DistnavError, match="another encoder"):
        load_selector(path, encoder_sha256="other")
    (tmp_path / "foreign.pt").write_bytes(b"not a torch file")
    with pytest.raises(DistnavError, match="foreign.pt: not a readable"):
        load_selector(tmp_path / "foreign.pt")
    torch.save({"weights": 1}, tmp_path / "other.pt")
    with pytest.raises(DistnavError, match="not a distnav selector"):
        load_selector(tmp_path / "other.pt")
    with pytest.raises(DistnavError, match="build-db"):
        load_selector(tmp_path / "missing.pt")


@pytest.fixture(scope="module")
def distinct_world(tmp_path_factory):
    return World.load(write_task(tmp_path_factory.mktemp("distinct"), distinct_rooms(), name="distinct"))


def pixels(images: np.ndarray) -> np.ndarray:
    """A trivial embedding: the image average-pooled 4×4, flattened."""
    x = torch.from_numpy(images).float().permute(0, 3, 1, 2) / 255
    return torch.nn.functional.avg_pool2d(x, 4).flatten(1).numpy()


@pytest.mark.parametrize("embedding", ["pixels", "random_encoder"])
def test_selector_reaches_95_percent_on_regions_that_look_different(distinct_world, tmp_path, embedding):
    if embedding == "pixels":
        embed = pixels
    else:
        torch.manual_seed(0)
        models = RegionModels(ModelConfig(resolution=32), distinct_world.region_names)
        embed = model_embed_fn(models)
    db = build_database(distinct_world, embed, tmp_path / "embeddings.h5", extra=48, progress=False,
                        encoder_sha256="x" if embedding == "pixels" else encoder_digest(models.encoder))
    report = fit_selector(db.embeddings, db.regions, db.cells, db.region_names, seed=0)
    assert report.holdout_size >= 40
    assert report.scores[report.best].accuracy >= 0.95, report.format()
    # The kept selector, refit on everything, labels the off-grid views it was fit on, too.
    assert (report.selector.predict(db.embeddings[db.is_extra]) == db.regions[db.is_extra]).mean() >= 0.95


def test_cnn_selector_fine_tunes_a_copy_of_the_encoder_on_the_views(distinct_world, tmp_path):
    torch.manual_seed(0)
    models = RegionModels(ModelConfig(resolution=distinct_world.task.agent.resolution), distinct_world.region_names)
    before = {k: v.clone() for k, v in models.encoder.state_dict().items()}
    distinct_world.ensure_cache(progress=False)
    images = np.array(distinct_world.open_cache().images)  # a writable copy of the read-only cache
    labels = distinct_world.pose_region
    cells = np.arange(len(images)) // distinct_world.grid.num_headings
    embeddings = model_embed_fn(models)(images)
    report = fit_selector(embeddings, labels, cells, distinct_world.region_names, kinds=("knn", "cnn"), seed=0,
                          images=images, models=models)
    assert set(report.scores) == {"knn", "cnn"}
    assert report.scores["cnn"].accuracy >= 0.95, report.format()
    # The run's shared encoder is untouched: the selector trained a copy.
    assert all(torch.equal(before[k], v) for k, v in models.encoder.state_dict().items())
    cnn = fit_selector(embeddings, labels, cells, distinct_world.region_names, kinds=("cnn",), images=images,
                       models=models)
    path = save_selector(tmp_path / "selector.pt", cnn, {"scene_hash": "s", "encoder_sha256": "e"})
    loaded = load_selector(path, scene_hash="s", encoder_sha256="e")
    assert loaded.kind == "cnn" and loaded.uses_images
    assert np.array_equal(loaded.predict(embeddings, images), cnn.selector.predict(embeddings, images))
    with pytest.raises(ValueError, match="images"):
        loaded.predict(embeddings)
    with pytest.raises(DistnavError, match="one image per database entry"):
        fit_selector(embeddings, labels, cells, distinct_world.region_names, kinds=("cnn",), models=models)


def test_the_cnn_selector_trains_longer_on_a_larger_database():
    """20 passes over the views by default, within [600, 4000] steps (a fixed count starved Task 3's 10k views);
    the resolved count is what the selector file records."""
    from distnav.nav.selector.cnn import CNNSelector, default_steps

    assert [default_steps(views, 64) for views in (812, 3200, 9928, 100_000)] == [600, 1000, 3103, 4000]
    config = ModelConfig(resolution=16, aux=False)
    tiny = CNNSelector(["a", "b"], config, batch_size=8).fit(
        np.random.default_rng(0).integers(0, 255, (16, 16, 16, 3), dtype=np.uint8), np.arange(16) % 2)
    assert tiny.steps == 600 and tiny.state()["steps"] == 600
    assert CNNSelector(["a", "b"], config, steps=5).fit(
        np.zeros((4, 16, 16, 3), dtype=np.uint8), np.array([0, 1, 0, 1])).steps == 5
