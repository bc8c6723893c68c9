"""bf16 autocast for training and inference: the same model in bf16 agrees with fp32, learns, and
'auto' never picks bf16 on a CPU without bf16 matrix engines."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
import torch
import yaml

from distnav import precision as prec
from distnav.model import ModelConfig, RegionModels
from distnav.nav.selector import CNNSelector, make_selector
from distnav.runs import load_checkpoint, open_run
from distnav.train_config import profile_config
from distnav.train import precision_probe as probe
from distnav.train.trainer import prepare, train
from conftest import TINY_TRAIN, run
from scenes import tiny_task


def test_bf16_and_fp32_forward_passes_agree_on_the_same_weights():
    torch.manual_seed(0)
    models = RegionModels(ModelConfig(resolution=64), ["a"]).eval()
    images = np.random.default_rng(0).integers(0, 256, (8, 64, 64, 3), dtype=np.uint8)
    goal, hidden = np.tile([1.0, 2.0, 0.5], (8, 1)), models.initial_hidden(8)
    with torch.no_grad():
        emb32 = models.embed(images)
        logits32, value32, _ = models.act("a", emb32, goal, hidden)
        models.use_precision("bf16")
        emb16 = models.embed(images)
        logits16, value16, (h16, _) = models.act("a", emb16, goal, hidden)
    assert models.precision == "bf16" and emb16.dtype == logits16.dtype == h16.dtype == torch.float32
    assert models.encoder.fc.weight.dtype == torch.float32  # the weights stay fp32
    scale = emb32.abs().max()
    assert not torch.equal(emb16, emb32)  # it did compute in bf16 ...
    assert (emb16 - emb32).abs().max() < 0.02 * scale  # ... within bf16's 8-bit mantissa
    assert torch.allclose(logits16, logits32, atol=2e-3) and torch.allclose(value16, value32, atol=2e-3)


def test_auto_resolves_to_fp32_without_bf16_engines_and_to_bf16_with_them(monkeypatch):
    monkeypatch.setattr(prec, "cpu_has_bf16_engines", lambda: False)
    assert prec.resolve_precision("auto")[0] == "fp32"
    assert prec.resolve_precision("bf16")[0] == "bf16"  # asked for explicitly: honoured
    monkeypatch.setattr(prec, "cpu_has_bf16_engines", lambda: True)
    assert prec.resolve_precision("auto")[0] == "bf16"
    assert prec.resolve_precision("fp32")[0] == "fp32"


def test_auto_trains_in_bf16_only_where_a_probe_finds_it_faster(tmp_path, monkeypatch):
    task = str(tiny_task(tmp_path / "task"))
    probed = []
    monkeypatch.setattr(probe, "bf16_speedup", lambda cfg, resolution: probed.append(resolution) or ratio)
    monkeypatch.setattr(probe, "cpu_has_bf16_engines", lambda: False)
    ratio = 3.0
    setup = prepare(profile_config(task=task, out=str(tmp_path / "a")))
    assert setup.cfg.precision == "fp32" and probed == []  # no engines: fp32, nothing measured
    monkeypatch.setattr(probe, "cpu_has_bf16_engines", lambda: True)
    setup = prepare(profile_config(task=task, out=str(tmp_path / "b")))
    assert setup.cfg.precision == "bf16" and probed == [32] and "3.00×" in setup.precision_note
    ratio = 0.9  # slower in bf16 (small images, few envs): fp32
    assert prepare(profile_config(task=task, out=str(tmp_path / "c"))).cfg.precision == "fp32"
    assert prepare(profile_config(task=task, out=str(tmp_path / "d"), precision="bf16")).cfg.precision == "bf16"


def test_the_probe_measures_both_precisions_on_the_runs_model(monkeypatch):
    # Not timed (the measured ratio is `make bench`'s, experiments/bench_train.py): a fake clock makes each
    # update of fp32 take 3 s and of bf16 2 s, so the ratio is exactly 1.5 if each precision's own updates
    # are the ones timed, and both precisions ran their warm-up and PROBE_UPDATES updates in turn.
    ran, now = [], [0.0]

    def fake_autocast(precision):  # entered between an update's two clock readings: its time passes here
        ran.append(precision)
        now[0] += {"fp32": 3.0, "bf16": 2.0}[precision]
        return prec.autocast(precision)

    monkeypatch.setattr(probe, "autocast", fake_autocast)
    monkeypatch.setattr(probe, "time", SimpleNamespace(perf_counter=lambda: now[0]))
    threads = torch.get_num_threads()
    ratio = probe.bf16_speedup(profile_config(envs_per_worker=2, n_steps=2), 32)
    assert ran == ["fp32", "bf16"] * (probe.PROBE_UPDATES + 1)
    assert ratio == pytest.approx(1.5)
    assert torch.get_num_threads() == threads  # the probe's one thread is given back


@pytest.mark.skipif(not prec.cpu_has_bf16_engines(),
                    reason="bf16 is emulated on a CPU without bf16 engines (on an AMD EPYC without them this test "
                           "had trained 18k of its 36k frames after 4 minutes), and --precision auto picks fp32 there")
def test_a_bf16_run_learns_the_tiny_room_within_a_frame_budget(tmp_path):
    """The frame-budget learning test of tests/test_train.py, in bf16 (36k frames instead of 30k: bf16 rounding
    costs a little per frame on this 32² task; the bar is the same)."""
    task = tiny_task(tmp_path / "task")
    cfg = profile_config("paper", task=str(task), out=str(tmp_path / "run"), envs_per_worker=4, n_steps=10,
                         max_episode_steps=15, progress_interval=60.0, tensorboard=False, max_frames=36_000,
                         precision="bf16")
    result = train(cfg)
    assert result.status == "budget"
    rows = (tmp_path / "run" / "episodes.csv").read_text().splitlines()[1:]
    success = [int(r.split(",")[5]) for r in rows]
    assert sum(success[:100]) / 100 < 0.6 and sum(success[-100:]) / 100 >= 0.9


def test_the_precision_is_saved_resumed_and_inherited_by_evaluation(tmp_path):
    out = tmp_path / "run"
    code, text = run("train", "--task", tiny_task(tmp_path / "task"), *TINY_TRAIN, "--precision", "bf16", "--out", out)
    assert code == 0 and "bf16" in text, text
    assert yaml.safe_load((out / "config.yaml").read_text())["train"]["precision"] == "bf16"
    code, text = run("train", "--resume", out, "--max-frames", 240)
    assert code == 0, text
    assert load_checkpoint(out).train["precision"] == "bf16" and load_checkpoint(out).counters["frames"] >= 240
    assert yaml.safe_load((out / "config.yaml").read_text())["train"]["precision"] == "bf16"
    assert open_run(out).models.precision == "bf16"  # build-db, the navigator and evaluate compute in it
    assert open_run(out, precision="fp32").models.precision == "fp32"  # unless told otherwise


@pytest.mark.parametrize("bad", ["fp16", "double"])
def test_an_unknown_precision_is_refused(bad):
    with pytest.raises(Exception, match="precision"):
        prec.resolve_precision(bad)


def test_the_cnn_selector_fits_and_predicts_in_the_runs_precision():
    rng = np.random.default_rng(0)
    views = np.concatenate([rng.integers(0, 100, (24, 32, 32, 3)), rng.integers(150, 256, (24, 32, 32, 3))])
    labels = np.array([0] * 24 + [1] * 24)
    models = RegionModels(ModelConfig(resolution=32), ["a", "b"]).use_precision("bf16")
    selector = make_selector("cnn", ["a", "b"], models=models)
    assert selector.precision == "bf16"
    selector.steps = 20  # with the learning rate falling to zero over them (10 left it at chance: 0.5)
    selector.fit(views.astype(np.uint8), labels)
    assert (selector.predict(None, views.astype(np.uint8)) == labels).mean() == 1.0
    assert CNNSelector.from_state(["a", "b"], selector.state()).precision == "bf16"  # saved in selector.pt
