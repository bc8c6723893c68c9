"""The CNN selector (not in the paper): a copy of the run's encoder plus a linear layer, fine-tuned on the views."""

from __future__ import annotations

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from distnav.config import ModelConfig, from_dict, to_dict
from distnav.errors import DistnavError
from distnav.model import Encoder, images_to_tensor
from distnav.nav.selector.base import RegionSelector, class_weights
from distnav.precision import autocast, memory_format


MIN_STEPS, PASSES, MAX_STEPS = 600, 20, 4000
"""The default training length of the CNN selector: PASSES passes over the views, within [MIN_STEPS, MAX_STEPS]."""


def default_steps(views: int, batch_size: int) -> int:
    """Adam steps for PASSES passes over ``views`` views in batches of ``batch_size``, within [MIN_STEPS, MAX_STEPS]."""
    return min(MAX_STEPS, max(MIN_STEPS, -(-PASSES * views // batch_size)))


class CNNSelector(RegionSelector):
    """The run's encoder (a copy) → Linear(D, R), fine-tuned on (B, H, W, 3) uint8 views with cross-entropy.

    ``steps`` Adam steps of ``batch_size`` views; by default enough for :data:`PASSES` passes over the
    views, at least :data:`MIN_STEPS` and at most :data:`MAX_STEPS` (600 × 64 on Task 1: about 47 passes
    over its 812 training views, 86–94 % held-out accuracy after 4 minutes of shaped training; Task 3's
    9,928 views get 3,103, where 600 left it at 82 % held-out). Training jitters
    each view's brightness and contrast (±20 %) so that the classifier leans on layout rather than
    exact pixel values; inverse-frequency class weights. The learning rate falls linearly from ``lr`` to
    zero over the steps, so the weights kept are those of a settled fine-tune rather than of its last
    step at full rate: at a constant 1e-3, one Task 2 refit (seed 0, 977 steps over its 3,124 views) ended
    on a loss spike in its last few steps and labelled only 75 % of its own training views, where the same
    fit with the decay labelled 99.4 % (the navigator it served was right at 55 % of its steps).
    ``precision`` 'bf16' fits and predicts under bf16 autocast (fp32 weights), like the run's own encoder.
    """

    kind = "cnn"
    uses_images = True

    def __init__(self, region_names: list[str], model_config: ModelConfig | None = None,
                 encoder_state: dict | None = None, steps: int | None = None, lr: float = 1e-3,
                 batch_size: int = 64, seed: int = 0, precision: str = "fp32"):
        super().__init__(region_names)
        self.model_config = model_config
        self.encoder_state = encoder_state
        self.steps = None if steps is None else int(steps)
        self.lr, self.batch_size, self.seed = float(lr), int(batch_size), int(seed)
        self.precision = precision
        self.net: nn.Sequential | None = None

    def _build(self) -> nn.Sequential:
        if self.model_config is None:
            raise DistnavError("the cnn selector needs the run's model config (fit it with fit_run_selector)")
        encoder = Encoder(self.model_config)
        if self.encoder_state is not None:
            encoder.load_state_dict(self.encoder_state)
        net = nn.Sequential(encoder, nn.Linear(self.model_config.embedding_dim, self.num_regions))
        # torch's stubs for Module.to omit its memory_format= form
        return net.to(memory_format=memory_format(self.precision))  # type: ignore[call-overload]

    def fit(self, images, labels) -> "CNNSelector":
        images = np.asarray(images)
        y = torch.as_tensor(np.asarray(labels), dtype=torch.long)
        generator = torch.Generator().manual_seed(self.seed)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(self.seed)
            self.net = self._build()
        weight = class_weights(y, self.num_regions)
        optimizer = torch.optim.Adam(self.net.parameters(), lr=self.lr)
        self.net.train()
        steps = self.steps or default_steps(len(y), self.batch_size)
        self.steps = steps  # saved resolved
        schedule = torch.optim.lr_scheduler.LambdaLR(optimizer, lambda done: 1.0 - done / steps)
        step = 0
        while step < steps:  # a fixed number of steps: the cost grows with the database up to MAX_STEPS
            order = torch.randperm(len(y), generator=generator)
            for start in range(0, len(y), self.batch_size):
                batch = order[start : start + self.batch_size]
                x = images_to_tensor(images[batch.numpy()])
                gain = 0.8 + 0.4 * torch.rand(len(batch), 1, 1, 1, generator=generator)
                bias = 0.1 * (torch.rand(len(batch), 1, 1, 1, generator=generator) - 0.5)
                with autocast(self.precision):
                    logits = self.net((x * gain + bias).clamp_(0.0, 1.0)).float()
                loss = F.cross_entropy(logits, y[batch], weight=weight)
                optimizer.zero_grad()
                loss.backward()
                optimizer.step()
                schedule.step()
                step += 1
                if step == steps:
                    break
        self.net.eval()
        return self

    def scores(self, images) -> torch.Tensor:
        if self.net is None:
            raise RuntimeError("CNNSelector.scores called before fit")
        with torch.no_grad(), autocast(self.precision):
            return self.net(images_to_tensor(images)).float()

    def state(self) -> dict:
        if self.net is None:
            raise RuntimeError("CNNSelector.state called before fit")
        return {"model_config": to_dict(self.model_config), "steps": self.steps, "lr": self.lr,
                "batch_size": self.batch_size, "seed": self.seed, "precision": self.precision,
                "net": self.net.state_dict()}

    @classmethod
    def from_state(cls, region_names, state) -> "CNNSelector":
        config = from_dict(ModelConfig, state["model_config"], "selector: model_config")
        sel = cls(region_names, config, None, **{k: state[k] for k in ("steps", "lr", "batch_size", "seed")},
                  precision=state.get("precision", "fp32"))  # selectors before bf16 were fp32
        sel.net = sel._build()
        sel.net.load_state_dict(state["net"])
        sel.net.eval()
        return sel
