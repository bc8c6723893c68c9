"""The memory a run's processes will need, estimated before any is started, against what the machine has free.

Twelve PPO workers at the built-in tasks' 256² (Task 3 with ``--goals any``) outgrew a 24 GiB machine in their
first update and were killed by the kernel's out-of-memory killer, minutes in (the design notes, 2026-12-25).
:func:`check_memory` refuses such a run in one line before it spawns anything, and names what fits.

A worker's peak is what it holds across its largest backward pass, on top of what it holds anyway:

* ``WORKER_BASE_BYTES``: torch, the model, the environments (anonymous memory; the observation cache is a
  read-only file mapping, which the kernel can always drop and read again, so it is not counted);
* PPO keeps its rollout's frames as uint8 (``n_steps × envs_per_worker`` images) and replays a minibatch of its
  environments' sequences (twice as many images with the mirror loss) in one forward and backward pass;
* A3C keeps every step's graph of its rollout until the update (``n_steps × envs_per_worker`` images).

An image's share is :func:`image_bytes` (its float input and every convolution's and linear layer's output, in
the encoder and the decoder) times a factor for what the autograd graph, the gradients and the allocator add: the
factors and the bases were fitted to the peak anonymous memory of one worker and of the trainer at 64² and 256²
(Task 3 any-goal PPO and Task 1's route A3C with the decoder, AMD EPYC, fp32; the design notes, 2026-12-25, "a run that does not fit"). The
trainer's own process validates the handoffs: all their episodes' environments, stepped together.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import torch
from torch import nn

from distnav.config import ModelConfig
from distnav.errors import ConfigError
from distnav.model import Decoder, Encoder
from distnav.train_config import TrainConfig

WORKER_BASE_BYTES = 230e6
"""A worker's anonymous memory besides its rollout and its backward pass (fitted to both updates' peaks alike)."""
TRAINER_BASE_BYTES = 400e6
"""The trainer's, besides its handoff validation (a little above the larger of Task 1's and Task 3's fits)."""
PPO_IMAGE_FACTOR = 3.6
"""A PPO minibatch's peak per image, in :func:`image_bytes`: one batch forward and backward at once."""
A3C_IMAGE_FACTOR = 1.3
"""An A3C rollout's per image, in :func:`image_bytes`: each step's graph, held until the update."""
VALIDATION_IMAGE_FACTOR = 1.5
"""The trainer's per validation episode, in :func:`image_bytes`."""
NO_MEMORY_CHECK = "--no-memory-check"
"""The `distnav train` flag that starts a run the estimate refuses."""


def image_bytes(model: ModelConfig) -> int:
    """Bytes of one image's float input and of every convolution's and linear layer's output for it, in the encoder
    and (with ``aux``) the decoder, at fp32: measured by running them once on a blank image."""
    parts: list[nn.Module] = [Encoder(model)] + ([Decoder(model)] if model.aux else [])
    total = 3 * model.resolution ** 2 * 4

    def count(module, inputs, output) -> None:
        nonlocal total
        total += output.numel() * 4

    hooks = [m.register_forward_hook(count) for part in parts for m in part.modules()
             if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d, nn.Linear))]
    try:
        with torch.no_grad():
            r = model.resolution
            embedding = parts[0](torch.zeros(1, 3, r, r))
            if model.aux:
                parts[1](embedding, torch.zeros(1, 3))
    finally:
        for hook in hooks:
            hook.remove()
    return total


@dataclass(frozen=True)
class MemoryEstimate:
    """A run's peak memory on one machine: ``workers`` workers of ``worker_bytes`` each, and the trainer's."""

    workers: int
    worker_bytes: float
    trainer_bytes: float
    why: str
    """What a worker's peak is mostly made of, in words."""

    @property
    def total(self) -> float:
        return self.workers * self.worker_bytes + self.trainer_bytes


def estimate(cfg: TrainConfig, workers: int, validation_episodes: int) -> MemoryEstimate:
    """The peak memory of a run of TrainConfig ``cfg`` (its model resolved) with ``workers`` workers on this
    machine, whose trainer validates ``validation_episodes`` episodes (see the module docstring)."""
    per_image = image_bytes(cfg.model)
    frames = cfg.n_steps * cfg.envs_per_worker
    r = cfg.model.resolution
    if cfg.algo == "ppo":
        images = cfg.n_steps * math.ceil(cfg.envs_per_worker / cfg.ppo_minibatches) * (2 if cfg.mirror_weight else 1)
        worker = WORKER_BASE_BYTES + frames * r * r * 3 + PPO_IMAGE_FACTOR * images * per_image
        why = f"PPO replays {images:,} images of {r}² at once" + (", a minibatch and its mirror"
                                                                  if cfg.mirror_weight else "")
    else:
        worker = WORKER_BASE_BYTES + A3C_IMAGE_FACTOR * frames * per_image
        why = f"A3C holds its rollout's {frames:,} steps of {r}² until the update"
    trainer = TRAINER_BASE_BYTES + VALIDATION_IMAGE_FACTOR * validation_episodes * per_image
    return MemoryEstimate(workers, worker, trainer, why)


def available_bytes(meminfo: Path = Path("/proc/meminfo")) -> float | None:
    """The memory the kernel says a new process can have without swapping (``MemAvailable``); None where unknown."""
    try:
        for line in meminfo.read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024.0
    except (OSError, ValueError, IndexError):
        return None
    return None


def gib(n: float) -> str:
    return f"{n / 2**30:.1f} GiB"


def check_memory(cfg: TrainConfig, workers: int, validation_episodes: int,
                 available: float | None = None) -> MemoryEstimate:
    """Refuse (one :class:`ConfigError` line) a run whose :func:`estimate` exceeds the ``available`` memory
    (default: :func:`available_bytes`; unknown: nothing refused), naming the resolution that fits; → the estimate."""
    need = estimate(cfg, workers, validation_episodes)
    available = available_bytes() if available is None else available
    if available is None or need.total <= available:
        return need
    r = cfg.model.resolution
    smaller = [s for s in (128, 64, 32) if s < r]
    fits = ""
    for side in smaller:
        other = estimate(dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, resolution=side)),
                         workers, validation_episodes)
        if other.total <= available:
            fits = f"--resolution {side} needs about {gib(other.total)}; "
            break
    raise ConfigError(
        f"train: {workers} worker{'s' if workers != 1 else ''} at {r}² need about {gib(workers * need.worker_bytes)} "
        f"({gib(need.worker_bytes)} each: {need.why}) and the trainer {gib(need.trainer_bytes)}, but this machine "
        f"has {gib(available)} available: {fits}fewer --workers or --envs-per-worker need less "
        f"({NO_MEMORY_CHECK} starts it anyway)")
