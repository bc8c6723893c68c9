"""The model selector (paper Fig. 6): a classifier from an image embedding to the region whose model acts.

Three implementations of :class:`RegionSelector` (a :class:`distnav.nav.protocols.Selector`: every
kind's ``predict(embeddings, images)`` takes both and reads what it classifies), compared on a
held-out split of the database:

* :class:`KNNSelector` (:mod:`.knn`) — the k nearest database embeddings by cosine similarity vote
  for their region, each vote weighted by its similarity. No training; its cost grows with the database.
* :class:`MLPSelector` (:mod:`.mlp`) — a small torch classifier (standardised input → one hidden
  layer → region logits) trained with Adam and cross-entropy; its cost is fixed.
* :class:`CNNSelector` (:mod:`.cnn`) — not in the paper: a copy of the run's trained encoder plus a
  linear layer, fine-tuned on the cached views to classify the region. The navigation encoder is
  trained for control only, and its embeddings separate regions poorly where views look alike (a
  corridor end against a room's wall); fine-tuning a copy keeps the shared encoder untouched. It
  reads the image rather than the embedding (``uses_images``).

:func:`fit_selector` (:mod:`.fitting`) splits the database by *cell* (every heading of a held-out
cell is held out, so no held-out view has a training view from the same spot), fits each kind on the
rest, scores them on the held-out cells (:mod:`.scoring`: accuracy, per-region precision and recall,
confusion matrix), keeps the more accurate (ties: the first kind given), and refits it on the whole
database; the refit is then scored on that database, and refit again with the next seed when it labels
its own views more than five points worse than its held-out fit labelled unseen ones (a fit that ended
badly). The held-out numbers and the refit's are saved with the selector in ``RUN/selector.pt``
(:mod:`.files`).
"""

from distnav.nav.selector.base import RegionSelector
from distnav.nav.selector.cnn import CNNSelector
from distnav.nav.selector.files import SELECTOR_FORMAT, load_selector, save_selector
from distnav.nav.selector.fitting import fit_run_selector, fit_selector
from distnav.nav.selector.kinds import EMBEDDING_KINDS, KINDS, SELECTOR_CLASSES, make_selector
from distnav.nav.selector.knn import KNNSelector
from distnav.nav.selector.mlp import MLPSelector
from distnav.nav.selector.scoring import (
    SelectorReport,
    SelectorScore,
    confusion_matrix,
    format_scores,
    holdout_cells,
    precision_recall,
    score_selector,
)

__all__ = [
    "CNNSelector", "EMBEDDING_KINDS", "KINDS", "KNNSelector", "MLPSelector", "RegionSelector", "SELECTOR_CLASSES",
    "SELECTOR_FORMAT", "SelectorReport", "SelectorScore", "confusion_matrix", "fit_run_selector", "fit_selector",
    "format_scores", "holdout_cells", "load_selector", "make_selector", "precision_recall", "save_selector",
    "score_selector",
]
