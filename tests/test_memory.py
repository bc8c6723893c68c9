"""The memory estimate a run is checked against before it starts (distnav.train.memory)."""

from __future__ import annotations

import dataclasses

import pytest

from conftest import TINY_TRAIN, assert_error
from distnav.config import ModelConfig
from distnav.errors import ConfigError
from distnav.train import memory
from distnav.train_config import profile_config
from scenes import tiny_task

GIB = 2.0 ** 30


def test_an_images_bytes_are_its_input_and_every_layers_output_counted_by_hand():
    # 16²: the 4×4 stride-4 convolution gives 32 × 4 × 4 and the encoder stops there; then the 256-wide linear layer
    assert memory.image_bytes(ModelConfig(resolution=16, aux=False)) == 4 * (3 * 16 * 16 + 32 * 4 * 4 + 256)
    # 32²: one 3×3 stride-2 convolution more (32 × 4 × 4 from 8 × 8); the decoder adds its linear layer's 64 × 4 × 4,
    # then its transposed convolutions 4 → 8 → 16 (32, then 16 channels) → 32 (the three colours)
    encoder = 3 * 32 * 32 + 32 * 8 * 8 + 32 * 4 * 4 + 256
    decoder = 64 * 4 * 4 + 32 * 8 * 8 + 16 * 16 * 16 + 3 * 32 * 32
    assert memory.image_bytes(ModelConfig(resolution=32, aux=True)) == 4 * (encoder + decoder)


def test_a_workers_peak_is_its_base_its_rollout_and_the_images_of_its_largest_backward_pass():
    ppo = profile_config(task="3", goals="any")
    ppo = dataclasses.replace(ppo, model=dataclasses.replace(ppo.model, resolution=64, aux=False))
    per = memory.image_bytes(ppo.model)
    need = memory.estimate(ppo, workers=12, validation_episodes=296)
    images = ppo.n_steps * ppo.envs_per_worker // ppo.ppo_minibatches * 2  # a minibatch and its mirror
    assert need.worker_bytes == pytest.approx(memory.WORKER_BASE_BYTES + ppo.n_steps * ppo.envs_per_worker * 64 * 64 * 3
                                              + memory.PPO_IMAGE_FACTOR * images * per)
    assert need.trainer_bytes == pytest.approx(memory.TRAINER_BASE_BYTES + memory.VALIDATION_IMAGE_FACTOR * 296 * per)
    assert need.total == pytest.approx(12 * need.worker_bytes + need.trainer_bytes)
    assert "512 images of 64²" in need.why and "mirror" in need.why
    a3c = dataclasses.replace(ppo, algo="a3c", mirror_weight=0.0, n_steps=20, envs_per_worker=16)
    assert memory.estimate(a3c, 1, 0).worker_bytes == pytest.approx(
        memory.WORKER_BASE_BYTES + memory.A3C_IMAGE_FACTOR * 320 * per)
    # four times the pixels: the images' share grows with them, the base does not
    big = memory.estimate(dataclasses.replace(ppo, model=dataclasses.replace(ppo.model, resolution=256)), 12, 296)
    assert 4 * need.worker_bytes < big.worker_bytes < 16 * need.worker_bytes


def test_a_run_that_does_not_fit_is_refused_in_one_line_naming_the_resolution_that_does():
    cfg = profile_config(task="3", goals="any")
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, resolution=256, aux=False))
    small = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, resolution=64))
    room = memory.estimate(small, 12, 296).total * 1.01
    assert memory.check_memory(small, 12, 296, available=room).total <= room
    with pytest.raises(ConfigError) as refused:
        memory.check_memory(cfg, 12, 296, available=room)
    line = str(refused.value)
    assert "\n" not in line and line.startswith("train: 12 workers at 256² need about ")
    assert "--resolution 64 needs about" in line and "--no-memory-check" in line
    with pytest.raises(ConfigError) as refused:  # nothing smaller fits either: no resolution is named
        memory.check_memory(cfg, 12, 296, available=GIB / 8)
    assert "--resolution" not in str(refused.value) and "fewer --workers" in str(refused.value)


def test_an_unknown_amount_of_memory_refuses_nothing(tmp_path):
    assert memory.available_bytes(tmp_path / "meminfo") is None
    (tmp_path / "meminfo").write_text("MemTotal:       24000000 kB\nMemAvailable:   20000000 kB\n")
    assert memory.available_bytes(tmp_path / "meminfo") == 20000000 * 1024


def test_train_refuses_before_it_touches_the_run_directory_and_starts_with_no_memory_check(tmp_path, monkeypatch):
    from distnav.train import trainer

    task = tiny_task(tmp_path / "task")
    out = tmp_path / "run"
    out.mkdir()
    (out / "episodes.csv").write_text("an earlier run's\n")
    monkeypatch.setattr(memory, "available_bytes", lambda: GIB / 16)
    line = assert_error(["train", "--task", task, *TINY_TRAIN, "--out", out, "--force"], "need about", "available")
    assert "--no-memory-check" in line
    assert (out / "episodes.csv").read_text() == "an earlier run's\n"  # --force removed nothing

    def started(setup, checkpoint, echo=None):
        assert setup.memory is not None and setup.memory.total > GIB / 16  # estimated, and let through
        raise ConfigError("the run would start here")

    monkeypatch.setattr(trainer, "run", started)
    assert_error(["train", "--task", task, *TINY_TRAIN, "--out", out, "--force", "--no-memory-check"],
                 "the run would start here")
