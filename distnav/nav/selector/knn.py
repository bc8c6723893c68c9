"""The kNN selector: a similarity-weighted vote of the nearest database embeddings (no training)."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn.functional as F

from distnav.nav.selector.base import RegionSelector, as_tensor


class KNNSelector(RegionSelector):
    """Similarity-weighted vote of the ``k`` nearest database embeddings by cosine similarity."""

    kind = "knn"

    def __init__(self, region_names: list[str], k: int = 5):
        super().__init__(region_names)
        self.k = int(k)
        self.bank = torch.zeros(0, 1)
        self.labels = torch.zeros(0, dtype=torch.long)

    def fit(self, embeddings, labels) -> "KNNSelector":
        self.bank = F.normalize(as_tensor(embeddings), dim=1).contiguous()
        self.labels = torch.as_tensor(np.asarray(labels), dtype=torch.long)
        return self

    def scores(self, embeddings) -> torch.Tensor:
        query = F.normalize(as_tensor(embeddings), dim=1)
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
