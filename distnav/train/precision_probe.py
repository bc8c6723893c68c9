"""Which precision a run trains in: ``--precision auto`` decided by a short probe of the run's own update.

bf16 pays casts and layout changes that only larger images and batches earn back, so the CPU's
capabilities alone do not decide: on our AMX machine the probe measured 0.94× at 32² with 4 envs,
1.04× at 64² with 4, 1.42× at 64² with 16 and 2.28× at 256² with 16.
"""

from __future__ import annotations

import dataclasses
import time

import torch

from distnav.model import RegionModels, images_to_tensor
from distnav.precision import autocast, cpu_has_bf16_engines, memory_format
from distnav.train_config import TrainConfig

PROBE_UPDATES = 3
"""Timed updates per precision (after one that warms up)."""
PROBE_MARGIN = 1.05
"""'auto' picks bf16 when it is at least this many times as fast as fp32 in the probe."""


def training_precision(cfg: TrainConfig) -> tuple[str, str]:
    """The precision a run trains in, and why: as asked; for 'auto', fp32 on a CPU without bf16 matrix
    engines, else whichever of bf16 and fp32 ran a worker's update faster in :func:`bf16_speedup`."""
    if cfg.precision != "auto":
        return cfg.precision, "as asked"
    if not cpu_has_bf16_engines():
        return "fp32", "auto: this CPU has no bf16 matrix engines"
    ratio = bf16_speedup(cfg, cfg.model.resolution)
    choice = "bf16" if ratio >= PROBE_MARGIN else "fp32"
    return choice, f"auto: bf16 ran {ratio:.2f}× as fast as fp32 in a {PROBE_UPDATES}-update probe"



def bf16_speedup(cfg: TrainConfig, resolution: int) -> float:
    """fp32 time ÷ bf16 time of a worker's update on random views, the model alone on one thread: n_steps
    forward steps of envs_per_worker views through encoder and head (the LSTM state chained), the decoder
    over the whole rollout, backward. The best of PROBE_UPDATES updates after one to warm up, the two
    precisions taking turns."""
    model_cfg = dataclasses.replace(cfg.model, resolution=resolution)
    envs, steps = cfg.envs_per_worker, cfg.n_steps
    images = torch.randint(0, 256, (envs, resolution, resolution, 3), dtype=torch.uint8)
    goal, last = torch.zeros(envs, 3), torch.zeros(envs, 3)
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    # torch's stubs for Module.to omit its memory_format= form
    models = {p: RegionModels(model_cfg, ["probe"]).to(memory_format=memory_format(p))  # type: ignore[call-overload]
              for p in ("fp32", "bf16")}
    seconds = dict.fromkeys(models, float("inf"))
    try:
        # The precisions take turns, update by update: a machine whose load changes during the probe slows
        # both alike, rather than whichever happened to run second.
        for _ in range(PROBE_UPDATES + 1):
            for precision, model in models.items():
                head = model.head("probe")
                start = time.perf_counter()
                with autocast(precision):
                    hidden, loss, embeddings = model.initial_hidden(envs), torch.zeros(()), []
                    for _ in range(steps):
                        embedding = model.encoder(images_to_tensor(images))
                        logits, value, hidden = head(embedding, goal, hidden, last, goal)  # a pose too, for heads that read one
                        loss = loss + logits.float().logsumexp(1).mean() + value.float().square().mean()
                        embeddings.append(embedding)
                    if model.decoder is not None:
                        loss = loss + model.decoder(torch.cat(embeddings), last.repeat(steps, 1)).float().mean()
                loss.backward()
                seconds[precision] = min(seconds[precision], time.perf_counter() - start)
    finally:
        torch.set_num_threads(threads)
    return seconds["fp32"] / seconds["bf16"]
