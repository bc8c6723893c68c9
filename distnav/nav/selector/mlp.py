"""The MLP selector: a small torch classifier of the standardised embeddings (fixed cost per call)."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from distnav.nav.selector.base import RegionSelector, as_tensor, class_weights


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
        x = as_tensor(embeddings)
        y = torch.as_tensor(np.asarray(labels), dtype=torch.long)
        generator = torch.Generator().manual_seed(self.seed)
        self.mean = x.mean(dim=0)
        self.std = x.std(dim=0).clamp_min(1e-3)
        x = (x - self.mean) / self.std
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.net = self._build(x.shape[1])
        class_weight = class_weights(y, self.num_regions)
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
            return self.net((as_tensor(embeddings) - self.mean) / self.std)

    def state(self) -> dict:
        if self.net is None:
            raise RuntimeError("MLPSelector.state called before fit")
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
