"""Scores of a selector on held-out cells: confusion matrix, per-region precision and recall, the report."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from distnav.errors import DistnavError
from distnav.nav.selector.base import RegionSelector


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
    refit_accuracy: float = float("nan")
    """The kept selector's accuracy on the whole database it was refit on (its own training views)."""
    refit_seed: int | None = None
    """The seed of that refit (``seed`` unless a refit fell short and another was kept)."""
    best: str = field(init=False)

    def __post_init__(self):
        self.best = self.selector.kind

    def to_dict(self) -> dict:
        return {
            "best": self.best, "train_size": self.train_size, "holdout_size": self.holdout_size, "seed": self.seed,
            "region_names": self.region_names, "scores": {k: s.to_dict() for k, s in self.scores.items()},
            "refit_accuracy": None if np.isnan(self.refit_accuracy) else round(self.refit_accuracy, 4),
            "refit_seed": self.refit_seed,
        }

    def format(self) -> str:
        """Human-readable lines: accuracy of each kind, then the kept one's precision/recall and confusion."""
        lines = [f"held-out split by cell: {self.train_size} train / {self.holdout_size} held-out embeddings"]
        for kind, s in self.scores.items():
            mark = "  (kept)" if kind == self.best else ""
            lines.append(f"  {kind}: held-out accuracy {s.accuracy:.3f}, fit {s.fit_seconds:.2f} s{mark}")
        if not np.isnan(self.refit_accuracy):
            lines.append(f"  {self.best} refit on all {self.train_size + self.holdout_size} embeddings "
                         f"(seed {self.refit_seed}): accuracy {self.refit_accuracy:.3f} on them")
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


SCORE_CHUNK = 1024
"""Views a selector labels at once when scored."""


def score_selector(selector: RegionSelector, embeddings: np.ndarray, labels: np.ndarray, fit_seconds: float = 0.0,
                   images: np.ndarray | None = None) -> SelectorScore:
    """How ``selector`` labels (N,) ``labels``'s views, from their embeddings (and ``images``, for the cnn kind)."""
    predicted = np.concatenate([  # in chunks: the cnn kind turns a whole Task 3 database into floats otherwise
        selector.predict(embeddings[i : i + SCORE_CHUNK], None if images is None else images[i : i + SCORE_CHUNK])
        for i in range(0, len(labels), SCORE_CHUNK)]) if len(labels) else np.zeros(0, dtype=np.int64)
    conf = confusion_matrix(labels, predicted, selector.num_regions)
    precision, recall = precision_recall(conf)
    accuracy = float((predicted == np.asarray(labels)).mean()) if len(labels) else float("nan")
    return SelectorScore(selector.kind, accuracy, conf, precision, recall, fit_seconds)
