"""Checkpoints: one self-contained file rebuilds every region model of a run, and resumes its training.

A checkpoint holds the model's config and weights, the shared optimizer's state, the trainer's
counters (frames, episodes per region and per worker, wall time), the resolved training config
and the resolved task with its hash — so evaluation can refuse a checkpoint of another task. It
is written to a temporary file and renamed, so a crash never leaves a half-written checkpoint.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch

from distnav import __version__
from distnav.config import TaskConfig, from_dict, stable_hash, to_dict
from distnav.errors import DistnavError
from distnav.model import ModelConfig, RegionModels
from distnav.world.scene import atomic_write

FORMAT = "distnav-region-models-v1"


def task_hash(world) -> str:
    """What a checkpoint is tied to: the scene geometry, the agent and camera, the regions and the goal."""
    known = getattr(world, "task_hash", None)
    if isinstance(known, str):
        return known
    task = world.task
    return stable_hash(world.folder.name, to_dict(task.agent), to_dict(task.regions), list(task.goal))


@dataclass
class Checkpoint:
    """A loaded checkpoint."""

    path: Path
    models: RegionModels
    task: TaskConfig
    task_hash: str
    train: dict
    """The resolved TrainConfig, as saved."""
    counters: dict
    """frames, episodes (per head), worker_episodes, updates, elapsed_s, episodes_logged."""
    optimizer: dict | None
    """The shared optimizer's state_dict."""
    status: str
    """Why it was written: 'periodic', 'budget' (training finished), 'interrupted' (Ctrl-C) or 'failed' (a worker died)."""


def save_checkpoint(
    path: Path,
    models: RegionModels,
    optimizer: torch.optim.Optimizer | None,
    counters: dict,
    task: TaskConfig,
    task_hash_value: str,
    train: dict,
    status: str = "periodic",
) -> None:
    """Write a checkpoint atomically (the weights are copied first: workers may be stepping them)."""
    weights = {k: v.detach().clone() for k, v in models.state_dict().items()}
    payload = {
        "format": FORMAT,
        "distnav_version": __version__,
        "model_config": to_dict(models.config),
        "region_names": models.region_names,
        "model": weights,
        "optimizer": optimizer.state_dict() if optimizer is not None else None,
        "counters": counters,
        "task": to_dict(task),
        "task_hash": task_hash_value,
        "train": train,
        "status": status,
    }
    atomic_write(Path(path), lambda tmp: torch.save(payload, tmp))


def load_checkpoint(path: str | Path, task_hash: str | None = None) -> Checkpoint:
    """Load a checkpoint (a file, or a run directory's ``checkpoint.pt``); refuse another task's."""
    path = Path(path)
    if path.is_dir():
        path = path / "checkpoint.pt"
    if not path.is_file():
        raise DistnavError(f"{path}: no such checkpoint (train first, or give RUN/checkpoint.pt)")
    try:
        payload: dict[str, Any] = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:
        first_line = (str(err).strip().splitlines() or [""])[0]
        raise DistnavError(f"{path}: not a readable checkpoint ({type(err).__name__}: {first_line})") from None
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise DistnavError(f"{path}: not a distnav checkpoint (expected format {FORMAT})")
    if task_hash is not None and payload["task_hash"] != task_hash:
        task_name = payload["task"].get("name", "?")
        raise DistnavError(
            f"{path}: this checkpoint was trained on another task or agent (task '{task_name}', hash "
            f"{payload['task_hash']}, expected {task_hash}); train on this task or pass the matching checkpoint"
        )
    config = from_dict(ModelConfig, payload["model_config"], f"{path}: model_config")
    models = RegionModels(config, list(payload["region_names"]))
    models.load_state_dict(payload["model"])
    task = from_dict(TaskConfig, payload["task"], f"{path}: task")
    return Checkpoint(
        path=path,
        models=models,
        task=task,
        task_hash=payload["task_hash"],
        train=payload["train"],
        counters=payload["counters"],
        optimizer=payload["optimizer"],
        status=payload["status"],
    )
