"""Fitting a selector: compare kinds on held-out cells, keep the best, refit it on the whole database."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from distnav.errors import DistnavError
from distnav.model import RegionModels
from distnav.nav.database import EmbeddingDatabase
from distnav.nav.selector.base import RegionSelector
from distnav.nav.selector.files import save_selector
from distnav.nav.selector.kinds import EMBEDDING_KINDS, KINDS, make_selector
from distnav.nav.selector.scoring import SelectorReport, SelectorScore, holdout_cells, score_selector
from distnav.runs import RunDir, TrainedRun

REFIT_TRIES, REFIT_TOLERANCE = 3, 0.05
"""Fits of the kept kind on the whole database, each with the next seed, until one labels the database's
views no more than REFIT_TOLERANCE worse than its held-out fit labelled the held-out ones; the best of them is
kept. (A sound refit can label its own views a little worse than the held-out fit did; the measurements behind
the five points are in docs/design-notes.md (2026-12-25, why Task 2's CNN selector failed).)"""


def fit_selector(
    embeddings: np.ndarray,
    labels: np.ndarray,
    cells: np.ndarray,
    region_names: list[str],
    kinds: tuple[str, ...] = EMBEDDING_KINDS,
    holdout_fraction: float = 0.2,
    seed: int = 0,
    images: np.ndarray | None = None,
    models: RegionModels | None = None,
) -> SelectorReport:
    """Compare ``kinds`` on held-out cells, keep the most accurate, refit it on everything and check the
    refit on everything (:data:`REFIT_TRIES`; see :mod:`distnav.nav.selector`).

    The cnn kind needs ``images`` (one view per entry) and the run's ``models`` (its encoder is the start).
    """
    embeddings = np.asarray(embeddings, dtype=np.float32)
    labels = np.asarray(labels, dtype=np.int64)
    held = holdout_cells(np.asarray(cells), holdout_fraction, seed)
    if "cnn" in kinds and (images is None or len(images) != len(labels)):
        raise DistnavError("the cnn selector is fit on the views themselves: give one image per database entry")

    def new(kind: str, rows: np.ndarray, fit_seed: int = seed) -> RegionSelector:
        selector = make_selector(kind, region_names, fit_seed, models)
        if not selector.uses_images:
            data = embeddings[rows]
        elif images is not None:
            data = images[rows]
        else:  # (checked above for the cnn kind, the one that reads images)
            raise DistnavError("the cnn selector is fit on the views themselves: give one image per database entry")
        return selector.fit(data, labels[rows])

    scores: dict[str, SelectorScore] = {}
    held_images = None if images is None else images[held]
    for kind in kinds:
        start = time.perf_counter()
        selector = new(kind, np.flatnonzero(~held))
        scores[kind] = score_selector(selector, embeddings[held], labels[held], time.perf_counter() - start,
                                      held_images)
    best = max(kinds, key=lambda k: (scores[k].accuracy, -kinds.index(k)))
    everything = np.arange(len(labels))
    refits: list[tuple[float, int, RegionSelector]] = []
    for attempt in range(REFIT_TRIES):  # the refit is checked: a fit on all the views must label them about as
        final = new(best, everything, seed + attempt)  # well as the held-out fit labelled views it had not seen
        accuracy = score_selector(final, embeddings, labels, images=images).accuracy
        refits.append((accuracy, seed + attempt, final))
        if accuracy >= scores[best].accuracy - REFIT_TOLERANCE:
            break
    accuracy, refit_seed, final = max(refits, key=lambda r: (r[0], -r[1]))
    return SelectorReport(final, scores, list(region_names), int((~held).sum()), int(held.sum()), seed,
                          refit_accuracy=accuracy, refit_seed=refit_seed)


def rows_for_heads(database: EmbeddingDatabase, heads: list[str] | None) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """(rows, their labels, the class names) a selector over ``heads`` is fit on: every row of the database,
    or, for a run over some of the task's regions (a shortened route), the views of those regions only."""
    names = list(database.region_names)
    if not heads or len(heads) == 1 or list(heads) == names or not set(heads) <= set(names):
        return np.arange(len(database.regions)), np.asarray(database.regions), names
    index = [names.index(h) for h in heads]
    remap = np.full(len(names), -1, dtype=np.int64)
    remap[index] = np.arange(len(heads))
    keep = np.flatnonzero(np.isin(database.regions, index))
    return keep, remap[database.regions[keep]], list(heads)


def fit_run_selector(
    run_dir: Path, database: EmbeddingDatabase, kinds: tuple[str, ...] = KINDS, holdout_fraction: float = 0.2,
    seed: int = 0, run: TrainedRun | None = None,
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
    keep, regions, names = rows_for_heads(database, None if run is None else run.models.region_names)
    report = fit_selector(database.embeddings[keep], regions, database.cells[keep], names, kinds, holdout_fraction,
                          seed, None if images is None else images[keep], None if run is None else run.models)
    save_selector(RunDir(run_dir).selector, report, database.attrs)
    return report
