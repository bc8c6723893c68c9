"""The selector kinds by name, and a new selector of a kind."""

from __future__ import annotations

from distnav.errors import DistnavError
from distnav.model import RegionModels
from distnav.nav.selector.base import RegionSelector
from distnav.nav.selector.cnn import CNNSelector
from distnav.nav.selector.knn import KNNSelector
from distnav.nav.selector.mlp import MLPSelector

KINDS = ("knn", "mlp", "cnn")
EMBEDDING_KINDS = ("knn", "mlp")
"""The paper's selectors: classifiers of the database embeddings."""
SELECTOR_CLASSES: dict[str, type[RegionSelector]] = {"knn": KNNSelector, "mlp": MLPSelector, "cnn": CNNSelector}


def make_selector(kind: str, region_names: list[str], seed: int = 0,
                  models: RegionModels | None = None) -> RegionSelector:
    """A new selector of ``kind``; the cnn kind starts from the encoder of ``models`` (a RegionModels), copied."""
    if kind not in SELECTOR_CLASSES:
        raise DistnavError(f"unknown selector '{kind}' (choose from {', '.join(KINDS)})")
    if kind == "cnn":
        if models is None:
            raise DistnavError("the cnn selector starts from the run's encoder: give models=")
        state = {k: v.detach().clone() for k, v in models.encoder.state_dict().items()}
        return CNNSelector(region_names, models.config, state, seed=seed, precision=models.precision)
    return MLPSelector(region_names, seed=seed) if kind == "mlp" else KNNSelector(region_names)
