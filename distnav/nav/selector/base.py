"""The interface every selector kind implements, and the helpers the kinds share."""

from __future__ import annotations

from typing import Any

import numpy as np
import torch


def as_tensor(embeddings: Any) -> torch.Tensor:
    """(B, D) array or tensor → float32 tensor (no copy when it already is one)."""
    if isinstance(embeddings, torch.Tensor):
        return embeddings.detach().float()
    return torch.as_tensor(np.asarray(embeddings, dtype=np.float32))


def class_weights(labels: torch.Tensor, num_regions: int) -> torch.Tensor:
    """Inverse-frequency class weights (regions of very different size count alike)."""
    counts = torch.bincount(labels, minlength=num_regions).float()
    return torch.where(counts > 0, counts.sum() / counts.clamp_min(1) / num_regions, 0.0)


class RegionSelector:
    """Maps views to (B,) region indices into ``region_names``; a
    :class:`distnav.nav.protocols.Selector`.

    :meth:`predict` takes both the (B, D) float32 embeddings and the (B, H, W, 3) uint8 views they came
    from, and classifies the one its kind reads: ``uses_images`` False (kNN, MLP) the embeddings,
    True (CNN) the images. :meth:`fit` and :meth:`scores` take that one input only.
    """

    kind = ""
    uses_images = False
    """What :meth:`fit` and :meth:`scores` take: False, embeddings; True, images."""

    def __init__(self, region_names: list[str]):
        self.region_names = list(region_names)
        self.report: dict = {}
        """Held-out scores saved with the selector (filled in by :func:`~distnav.nav.selector.load_selector`)."""

    @property
    def num_regions(self) -> int:
        return len(self.region_names)

    def fit(self, data: np.ndarray, labels: np.ndarray) -> "RegionSelector":
        """Fit on (N, D) embeddings, or (N, H, W, 3) images for a kind that ``uses_images``, and (N,) labels."""
        raise NotImplementedError

    def scores(self, data: Any) -> torch.Tensor:
        """(B, R) float32: higher is more likely (votes for kNN, logits for the MLP and the CNN)."""
        raise NotImplementedError

    @torch.no_grad()
    def predict(self, embeddings: Any, images: Any = None) -> np.ndarray:
        """(B,) int64 region index of each view, from its embedding (or its image, if ``uses_images``)."""
        if self.uses_images:
            if images is None:
                raise ValueError(f"the {self.kind} selector classifies images: pass images=")
            return self.scores(images).argmax(dim=1).numpy()
        return self.scores(as_tensor(embeddings)).argmax(dim=1).numpy()

    def state(self) -> dict:
        raise NotImplementedError

    @classmethod
    def from_state(cls, region_names: list[str], state: dict) -> "RegionSelector":
        raise NotImplementedError
