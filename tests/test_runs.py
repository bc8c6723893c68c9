"""The run directory's files (distnav/runs.py): a checkpoint rebuilds the region models it saved."""

import numpy as np
import pytest
import torch

from distnav.config import load_task
from distnav.errors import DistnavError
from distnav.model import ModelConfig, RegionModels
from distnav.runs import load_checkpoint, load_models, save_checkpoint
from distnav.train.config import TrainConfig
from scenes import two_rooms, write_task


def test_checkpoint_rebuilds_every_region_model_and_refuses_another_task(tmp_path):
    task = load_task(write_task(tmp_path, two_rooms()))
    models = RegionModels(ModelConfig(resolution=32), ["room_a", "room_b"])
    path = tmp_path / "checkpoint.pt"
    counters = {"frames": 123, "episodes": [4, 5]}
    save_checkpoint(path, models, None, counters, task, "hash-1", TrainConfig(), status="budget")
    loaded = load_models(path, task_hash="hash-1")
    assert loaded.region_names == ["room_a", "room_b"]
    images = np.random.default_rng(2).integers(0, 256, (2, 32, 32, 3), dtype=np.uint8)
    with torch.no_grad():
        for name in loaded.region_names:
            a = models.act(name, models.embed(images), np.zeros((2, 3)), models.initial_hidden(2))[0]
            b = loaded.act(name, loaded.embed(images), np.zeros((2, 3)), loaded.initial_hidden(2))[0]
            assert torch.equal(a, b)
    ckpt = load_checkpoint(tmp_path)  # a run directory works too
    assert ckpt.counters == counters and ckpt.status == "budget" and ckpt.task.name == task.name
    with pytest.raises(DistnavError, match="another task"):
        load_models(path, task_hash="hash-2")
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(DistnavError, match="not a readable checkpoint"):
        load_checkpoint(junk)
    with pytest.raises(DistnavError, match="no such checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")
