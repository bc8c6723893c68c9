"""The model selector (paper Fig. 6): a classifier from an image embedding to the region whose model acts.

Three implementations behind one small interface, compared on a held-out split of the database:

* :class:`KNNSelector` — the k nearest database embeddings by cosine similarity vote for their
  region, each vote weighted by its similarity. No training; its cost grows with the database.
* :class:`MLPSelector` — a small torch classifier (standardised input → one hidden layer → region
  logits) trained with Adam and cross-entropy; its cost is fixed.
* :class:`CNNSelector` — not in the paper: a copy of the run's trained encoder plus a linear layer,
  fine-tuned on the cached views to classify the region. The navigation encoder is trained for
  control only, and its embeddings separate regions poorly where views look alike (a corridor end
  against a room's wall); fine-tuning a copy keeps the shared encoder untouched. It reads the
  image rather than the embedding (``predict(embeddings, images)``).

:func:`fit_selector` splits the database by *cell* (every heading of a held-out cell is held out,
so no held-out view has a training view from the same spot), fits each kind on the rest, scores
them on the held-out cells (accuracy, per-region precision and recall, confusion matrix), keeps the
more accurate (ties: the first kind given), and refits it on the whole database. The held-out
numbers are saved with the selector in ``RUN/selector.pt``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from distnav.errors import DistnavError

SELECTOR_FORMAT = "distnav-selector-v1"
SELECTOR_NAME = "selector.pt"
KINDS = ("knn", "mlp", "cnn")
EMBEDDING_KINDS = ("knn", "mlp")
"""The paper's selectors: classifiers of the database embeddings."""


def _as_tensor(embeddings: Any) -> torch.Tensor:
    """(B, D) array or tensor → float32 tensor (no copy when it already is one)."""
    if isinstance(embeddings, torch.Tensor):
        return embeddings.detach().float()
    return torch.as_tensor(np.asarray(embeddings, dtype=np.float32))


class RegionSelector:
    """Maps (B, D) float32 embeddings (or, for a selector that ``uses_images``, the (B, H, W, 3) uint8
    views they came from) to (B,) region indices into ``region_names``."""

    kind = ""
    uses_images = False

    def __init__(self, region_names: list[str]):
        self.region_names = list(region_names)
        self.report: dict = {}
        """Held-out scores saved with the selector (filled in by :func:`load_selector`)."""

    @property
    def num_regions(self) -> int:
        return len(self.region_names)

    def fit(self, embeddings: np.ndarray, labels: np.ndarray) -> "RegionSelector":
        raise NotImplementedError

    def scores(self, embeddings: Any) -> torch.Tensor:
        """(B, R) float32: higher is more likely (votes for kNN, logits for the MLP and the CNN)."""
        raise NotImplementedError

    @torch.no_grad()
    def predict(self, embeddings: Any, images: Any = None) -> np.ndarray:
        """(B,) int64 region index of each view, from its embedding (or its image, if ``uses_images``)."""
        if self.uses_images:
            if images is None:
                raise ValueError(f"the {self.kind} selector classifies images: pass images=")
            return self.scores(images).argmax(dim=1).numpy()
        return self.scores(_as_tensor(embeddings)).argmax(dim=1).numpy()

    def state(self) -> dict:
        raise NotImplementedError

    @classmethod
    def from_state(cls, region_names: list[str], state: dict) -> "RegionSelector":
        raise NotImplementedError


class KNNSelector(RegionSelector):
    """Similarity-weighted vote of the ``k`` nearest database embeddings by cosine similarity."""

    kind = "knn"

    def __init__(self, region_names: list[str], k: int = 5):
        super().__init__(region_names)
        self.k = int(k)
        self.bank = torch.zeros(0, 1)
        self.labels = torch.zeros(0, dtype=torch.long)

    def fit(self, embeddings, labels) -> "KNNSelector":
        self.bank = F.normalize(_as_tensor(embeddings), dim=1).contiguous()
        self.labels = torch.as_tensor(np.asarray(labels), dtype=torch.long)
        return self

    def scores(self, embeddings) -> torch.Tensor:
        query = F.normalize(_as_tensor(embeddings), dim=1)
        similarity = query @ self.bank.T  # (B, N)
        k = min(self.k, similarity.shape[1])
        top, index = similarity.topk(k, dim=1)
        # Shifted to be positive so a less similar neighbour never subtracts from its region's vote.
        weights = top + 1.0 + 1e-6
        votes = torch.zeros(len(query), self.num_regions)
        return votes.scatter_add_(1, self.labels[index], weights)

    def state(self) -> dict:
        return {"k": self.k, "bank": self.bank, "labels": self.labels}

    @classmethod
    def from_state(cls, region_names, state) -> "KNNSelector":
        sel = cls(region_names, k=int(state["k"]))
        sel.bank, sel.labels = state["bank"].float(), state["labels"].long()
        return sel


class MLPSelector(RegionSelector):
    """Standardised embedding → Linear(D, hidden) → ReLU → Linear(hidden, R); cross-entropy, Adam."""

    kind = "mlp"

    def __init__(
        self,
        region_names: list[str],
        hidden: int = 128,
        epochs: int = 60,
        lr: float = 3e-3,
        weight_decay: float = 1e-4,
        batch_size: int = 256,
        seed: int = 0,
    ):
        super().__init__(region_names)
        self.hidden, self.epochs, self.lr = int(hidden), int(epochs), float(lr)
        self.weight_decay, self.batch_size, self.seed = float(weight_decay), int(batch_size), int(seed)
        self.net: nn.Sequential | None = None
        self.mean = torch.zeros(1)
        self.std = torch.ones(1)

    def _build(self, dim: int) -> nn.Sequential:
        return nn.Sequential(nn.Linear(dim, self.hidden), nn.ReLU(), nn.Linear(self.hidden, self.num_regions))

    def fit(self, embeddings, labels) -> "MLPSelector":
        x = _as_tensor(embeddings)
        y = torch.as_tensor(np.asarray(labels), dtype=torch.long)
        generator = torch.Generator().manual_seed(self.seed)
        self.mean = x.mean(dim=0)
        self.std = x.std(dim=0).clamp_min(1e-3)
        x = (x - self.mean) / self.std
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.net = self._build(x.shape[1])
        class_weight = _class_weights(y, self.num_regions)
        optimizer = torch.optim.Adam(self.net.parameters(), lr=self.lr, weight_decay=self.weight_decay)
        for _ in range(self.epochs):
            order = torch.randperm(len(x), generator=generator)
            for start in range(0, len(x), self.batch_size):
                batch = order[start : start + self.batch_size]
                loss = F.cross_entropy(self.net(x[batch]), y[batch], weight=class_weight)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
        self.net.eval()
        return self

    def scores(self, embeddings) -> torch.Tensor:
        if self.net is None:
            raise RuntimeError("MLPSelector.scores called before fit")
        with torch.no_grad():
            return self.net((_as_tensor(embeddings) - self.mean) / self.std)

    def state(self) -> dict:
        return {
            "hidden": self.hidden, "epochs": self.epochs, "lr": self.lr, "weight_decay": self.weight_decay,
            "batch_size": self.batch_size, "seed": self.seed, "mean": self.mean, "std": self.std,
            "net": self.net.state_dict(),
        }

    @classmethod
    def from_state(cls, region_names, state) -> "MLPSelector":
        keys = ("hidden", "epochs", "lr", "weight_decay", "batch_size", "seed")
        sel = cls(region_names, **{k: state[k] for k in keys})
        sel.mean, sel.std = state["mean"].float(), state["std"].float()
        sel.net = sel._build(len(sel.mean))
        sel.net.load_state_dict(state["net"])
        sel.net.eval()
        return sel


def _class_weights(labels: torch.Tensor, num_regions: int) -> torch.Tensor:
    """Inverse-frequency class weights (regions of very different size count alike)."""
    counts = torch.bincount(labels, minlength=num_regions).float()
    return torch.where(counts > 0, counts.sum() / counts.clamp_min(1) / num_regions, 0.0)


class CNNSelector(RegionSelector):
    """The run's encoder (a copy) → Linear(D, R), fine-tuned on (B, H, W, 3) uint8 views with cross-entropy.

    ``steps`` Adam steps of ``batch_size`` views (600 × 64: about 47 passes over Task 1's 812
    training views; 86–94 % held-out accuracy after 4 minutes of shaped training). Training jitters
    each view's brightness and contrast (±20 %) so that the classifier leans on layout rather than
    exact pixel values; inverse-frequency class weights.
    """

    kind = "cnn"
    uses_images = True

    def __init__(self, region_names: list[str], model_config=None, encoder_state: dict | None = None,
                 steps: int = 600, lr: float = 1e-3, batch_size: int = 64, seed: int = 0):
        super().__init__(region_names)
        self.model_config = model_config
        self.encoder_state = encoder_state
        self.steps, self.lr, self.batch_size, self.seed = int(steps), float(lr), int(batch_size), int(seed)
        self.net: nn.Sequential | None = None

    def _build(self) -> nn.Sequential:
        from distnav.model import Encoder

        if self.model_config is None:
            raise DistnavError("the cnn selector needs the run's model config (fit it with fit_run_selector)")
        encoder = Encoder(self.model_config)
        if self.encoder_state is not None:
            encoder.load_state_dict(self.encoder_state)
        return nn.Sequential(encoder, nn.Linear(self.model_config.embedding_dim, self.num_regions))

    def fit(self, images, labels) -> "CNNSelector":
        from distnav.model import images_to_tensor

        images = np.asarray(images)
        y = torch.as_tensor(np.asarray(labels), dtype=torch.long)
        generator = torch.Generator().manual_seed(self.seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.net = self._build()
        weight = _class_weights(y, self.num_regions)
        optimizer = torch.optim.Adam(self.net.parameters(), lr=self.lr)
        self.net.train()
        step = 0
        while step < self.steps:  # a fixed number of steps: the cost does not grow with the database
            order = torch.randperm(len(y), generator=generator)
            for start in range(0, len(y), self.batch_size):
                batch = order[start : start + self.batch_size]
                x = images_to_tensor(images[batch.numpy()])
                gain = 0.8 + 0.4 * torch.rand(len(batch), 1, 1, 1, generator=generator)
                bias = 0.1 * (torch.rand(len(batch), 1, 1, 1, generator=generator) - 0.5)
                loss = F.cross_entropy(self.net((x * gain + bias).clamp_(0.0, 1.0)), y[batch], weight=weight)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                step += 1
                if step == self.steps:
                    break
        self.net.eval()
        return self

    def scores(self, images) -> torch.Tensor:
        from distnav.model import images_to_tensor

        if self.net is None:
            raise RuntimeError("CNNSelector.scores called before fit")
        with torch.no_grad():
            return self.net(images_to_tensor(images))

    def state(self) -> dict:
        from distnav.config import to_dict

        return {"model_config": to_dict(self.model_config), "steps": self.steps, "lr": self.lr,
                "batch_size": self.batch_size, "seed": self.seed, "net": self.net.state_dict()}

    @classmethod
    def from_state(cls, region_names, state) -> "CNNSelector":
        from distnav.config import from_dict
        from distnav.model import ModelConfig

        config = from_dict(ModelConfig, state["model_config"], "selector: model_config")
        sel = cls(region_names, config, None, **{k: state[k] for k in ("steps", "lr", "batch_size", "seed")})
        sel.net = sel._build()
        sel.net.load_state_dict(state["net"])
        sel.net.eval()
        return sel


SELECTOR_CLASSES: dict[str, type[RegionSelector]] = {"knn": KNNSelector, "mlp": MLPSelector, "cnn": CNNSelector}


def make_selector(kind: str, region_names: list[str], seed: int = 0, models=None) -> RegionSelector:
    """A new selector of ``kind``; the cnn kind starts from the encoder of ``models`` (a RegionModels), copied."""
    if kind not in SELECTOR_CLASSES:
        raise DistnavError(f"unknown selector '{kind}' (choose from {', '.join(KINDS)})")
    if kind == "cnn":
        if models is None:
            raise DistnavError("the cnn selector starts from the run's encoder: give models=")
        state = {k: v.detach().clone() for k, v in models.encoder.state_dict().items()}
        return CNNSelector(region_names, models.config, state, seed=seed)
    return MLPSelector(region_names, seed=seed) if kind == "mlp" else KNNSelector(region_names)


# --------------------------------------------------------------------------------------------
# Scores
# --------------------------------------------------------------------------------------------
def confusion_matrix(true: np.ndarray, predicted: np.ndarray, num_regions: int) -> np.ndarray:
    """(R, R) int64: row = true region, column = predicted region."""
    conf = np.zeros((num_regions, num_regions), dtype=np.int64)
    np.add.at(conf, (np.asarray(true, dtype=np.int64), np.asarray(predicted, dtype=np.int64)), 1)
    return conf


def precision_recall(conf: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per-region precision (of the column) and recall (of the row); NaN where undefined."""
    tp = np.diag(conf).astype(np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        precision = tp / conf.sum(axis=0)
        recall = tp / conf.sum(axis=1)
    return precision, recall


def holdout_cells(cells: np.ndarray, fraction: float, seed: int) -> np.ndarray:
    """(N,) bool: the entries whose cell is in a random ``fraction`` of the distinct cells."""
    if not 0.0 < fraction < 1.0:
        raise DistnavError(f"held-out fraction must lie strictly between 0 and 1, got {fraction}")
    distinct = np.unique(cells)
    rng = np.random.default_rng(seed)
    count = max(1, int(round(fraction * len(distinct))))
    held = rng.choice(distinct, size=min(count, len(distinct) - 1), replace=False)
    return np.isin(cells, held)


@dataclass
class SelectorScore:
    """How one kind of selector did on the held-out cells."""

    kind: str
    accuracy: float
    confusion: np.ndarray
    precision: np.ndarray
    recall: np.ndarray
    fit_seconds: float

    def to_dict(self) -> dict:
        clean = lambda a: [None if np.isnan(v) else round(float(v), 4) for v in a]  # noqa: E731
        return {
            "kind": self.kind, "accuracy": round(self.accuracy, 4), "confusion": self.confusion.tolist(),
            "precision": clean(self.precision), "recall": clean(self.recall), "fit_seconds": round(self.fit_seconds, 3),
        }


@dataclass
class SelectorReport:
    """The comparison :func:`fit_selector` made, and the kept selector (refit on the whole database)."""

    selector: RegionSelector
    scores: dict[str, SelectorScore]
    region_names: list[str]
    train_size: int
    holdout_size: int
    seed: int
    best: str = field(init=False)

    def __post_init__(self):
        self.best = self.selector.kind

    def to_dict(self) -> dict:
        return {
            "best": self.best, "train_size": self.train_size, "holdout_size": self.holdout_size, "seed": self.seed,
            "region_names": self.region_names, "scores": {k: s.to_dict() for k, s in self.scores.items()},
        }

    def format(self) -> str:
        """Human-readable lines: accuracy of each kind, then the kept one's precision/recall and confusion."""
        lines = [f"held-out split by cell: {self.train_size} train / {self.holdout_size} held-out embeddings"]
        for kind, s in self.scores.items():
            mark = "  (kept)" if kind == self.best else ""
            lines.append(f"  {kind}: held-out accuracy {s.accuracy:.3f}, fit {s.fit_seconds:.2f} s{mark}")
        lines.append(format_scores(self.scores[self.best], self.region_names))
        return "\n".join(lines)


def format_scores(score: SelectorScore, region_names: list[str]) -> str:
    width = max(8, *(len(n) for n in region_names))
    fmt = lambda v: "   n/a" if np.isnan(v) else f"{v:6.3f}"  # noqa: E731
    lines = [f"  {'region':<{width}}  precision  recall"]
    for name, p, r in zip(region_names, score.precision, score.recall):
        lines.append(f"  {name:<{width}}     {fmt(p)}  {fmt(r)}")
    lines.append(f"  confusion matrix (rows: true region, columns: selected), {score.kind}:")
    lines.append("  " + " " * width + "".join(f" {n[:8]:>8}" for n in region_names))
    for name, row in zip(region_names, score.confusion):
        lines.append(f"  {name:<{width}}" + "".join(f" {v:>8d}" for v in row))
    return "\n".join(lines)


def score_selector(selector: RegionSelector, embeddings: np.ndarray, labels: np.ndarray, fit_seconds: float = 0.0,
                   images: np.ndarray | None = None):
    predicted = selector.predict(embeddings, images)
    conf = confusion_matrix(labels, predicted, selector.num_regions)
    precision, recall = precision_recall(conf)
    accuracy = float((predicted == np.asarray(labels)).mean()) if len(labels) else float("nan")
    return SelectorScore(selector.kind, accuracy, conf, precision, recall, fit_seconds)


def fit_selector(
    embeddings: np.ndarray,
    labels: np.ndarray,
    cells: np.ndarray,
    region_names: list[str],
    kinds: tuple[str, ...] = EMBEDDING_KINDS,
    holdout_fraction: float = 0.2,
    seed: int = 0,
    images: np.ndarray | None = None,
    models=None,
) -> SelectorReport:
    """Compare ``kinds`` on held-out cells, keep the most accurate, refit it on everything (see module doc).

    The cnn kind needs ``images`` (one view per entry) and the run's ``models`` (its encoder is the start).
    """
    embeddings = np.asarray(embeddings, dtype=np.float32)
    labels = np.asarray(labels, dtype=np.int64)
    held = holdout_cells(np.asarray(cells), holdout_fraction, seed)
    if "cnn" in kinds and (images is None or len(images) != len(labels)):
        raise DistnavError("the cnn selector is fit on the views themselves: give one image per database entry")

    def new(kind: str, rows: np.ndarray) -> RegionSelector:
        selector = make_selector(kind, region_names, seed, models)
        data = images[rows] if selector.uses_images else embeddings[rows]
        return selector.fit(data, labels[rows])

    scores: dict[str, SelectorScore] = {}
    held_images = None if images is None else images[held]
    for kind in kinds:
        start = time.perf_counter()
        selector = new(kind, np.flatnonzero(~held))
        scores[kind] = score_selector(selector, embeddings[held], labels[held], time.perf_counter() - start,
                                      held_images)
    best = max(kinds, key=lambda k: (scores[k].accuracy, -kinds.index(k)))
    final = new(best, np.arange(len(labels)))
    return SelectorReport(final, scores, list(region_names), int((~held).sum()), int(held.sum()), seed)


# --------------------------------------------------------------------------------------------
# Files
# --------------------------------------------------------------------------------------------
def save_selector(path: Path, report: SelectorReport, database_attrs: dict) -> Path:
    """Write the kept selector, its held-out scores and the database it was fit on (atomically)."""
    from distnav.world.scene import atomic_write

    payload = {
        "format": SELECTOR_FORMAT,
        "kind": report.selector.kind,
        "region_names": report.region_names,
        "state": report.selector.state(),
        "report": report.to_dict(),
        "database": {k: database_attrs[k] for k in ("scene_hash", "encoder_sha256") if k in database_attrs},
    }
    atomic_write(Path(path), lambda tmp: torch.save(payload, tmp))
    return Path(path)


def load_selector(path: Path, scene_hash: str | None = None, encoder_sha256: str | None = None) -> RegionSelector:
    """Read ``selector.pt``; refuse one fit for another scene or on another encoder's embeddings."""
    path = Path(path)
    if not path.is_file():
        raise DistnavError(f"{path}: no selector (run `distnav build-db --run {path.parent}` first)")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        raise DistnavError(
            f"{path}: not a readable distnav selector ({type(err).__name__}); "
            f"rerun `distnav build-db --run {path.parent}`"
        ) from None
    if not isinstance(payload, dict) or payload.get("format") != SELECTOR_FORMAT:
        raise DistnavError(f"{path}: not a distnav selector file (format {SELECTOR_FORMAT} expected)")
    from distnav.nav.database import check_provenance

    check_provenance(path, payload.get("database", {}), scene_hash, encoder_sha256)
    cls = SELECTOR_CLASSES.get(payload.get("kind"))
    if cls is None:
        raise DistnavError(f"{path}: unknown selector kind {payload.get('kind')!r}")
    selector = cls.from_state(payload["region_names"], payload["state"])
    selector.report = payload.get("report", {})
    return selector


def selector_latency(selector: RegionSelector, dim: int, calls: int = 200, batch: int = 1, image: int = 64) -> float:
    """Mean seconds of one ``predict`` call on a batch of ``batch`` random embeddings (and ``image``² random
    views, for a selector that reads images); benchmarks only."""
    x = torch.rand(batch, dim)
    views = np.random.default_rng(0).integers(0, 256, (batch, image, image, 3), dtype=np.uint8)
    selector.predict(x, views)
    start = time.perf_counter()
    for _ in range(calls):
        selector.predict(x, views)
    return (time.perf_counter() - start) / calls


def fit_run_selector(
    run_dir: Path, database, kinds: tuple[str, ...] = KINDS, holdout_fraction: float = 0.2, seed: int = 0,
    run=None,
) -> SelectorReport:
    """Fit the selector of a run on its database (see :func:`fit_selector`) and save ``RUN/selector.pt``.

    The cnn kind (it needs ``run``, a TrainedRun) is fit on the cached views the database embedded;
    it is left out of the comparison for a database with off-grid views (``--extra``), whose images
    are not kept."""
    images = None
    if "cnn" in kinds:
        if run is None or database.is_extra.any():
            if kinds == ("cnn",):
                raise DistnavError(f"{database.path}: the cnn selector is fit on the cached views only; "
                                   "build the database without --extra")
            kinds = tuple(k for k in kinds if k != "cnn")
        else:
            images = np.asarray(run.world.open_cache(database.attrs.get("backend", "auto")).images)[
                database.pose_index]
    report = fit_selector(
        database.embeddings, database.regions, database.cells, database.region_names, kinds, holdout_fraction, seed,
        images, None if run is None else run.models,
    )
    save_selector(Path(run_dir) / SELECTOR_NAME, report, database.attrs)
    return report
