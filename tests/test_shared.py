"""Sharing is real: one encoder in shared memory seen by every process, shared optimizer state, explicit gradient push."""

import io
import multiprocessing as mp

import pytest
import torch
import torch.nn as nn

from distnav.model import ModelConfig, RegionModels
from distnav.train.shared_optim import (
    SharedAdam,
    SharedRMSprop,
    clear_gradients,
    pull_parameters,
    push_gradients,
)

SPAWN = mp.get_context("spawn")
TIMEOUT = 60


def _shared_models():
    torch.manual_seed(0)
    models = RegionModels(ModelConfig(resolution=16), ["a", "b"])
    models.share_memory()
    return models


# -------------------------------------------------------------------------------------------- one process
@pytest.mark.parametrize("ours, theirs", [
    (lambda p: SharedAdam(p, lr=1e-2, eps=1e-8), lambda p: torch.optim.Adam(p, lr=1e-2, eps=1e-8)),
    (lambda p: SharedRMSprop(p, lr=1e-2, eps=0.1), lambda p: torch.optim.RMSprop(p, lr=1e-2, alpha=0.99, eps=0.1)),
])
def test_shared_optimizers_compute_torchs_updates(ours, theirs):
    torch.manual_seed(0)
    a = nn.Linear(4, 3)
    b = nn.Linear(4, 3)
    b.load_state_dict(a.state_dict())
    opt_a, opt_b = ours(a.parameters()).share_memory(), theirs(b.parameters())
    for step in range(6):
        x = torch.randn(8, 4)
        for model, opt in ((a, opt_a), (b, opt_b)):
            opt.zero_grad()
            model(x).pow(2).sum().backward()
            opt.step()
    for pa, pb in zip(a.parameters(), b.parameters()):
        assert torch.allclose(pa, pb, atol=1e-6)
    assert int(opt_a.state[a.weight]["step"]) == 6


def test_state_is_created_eagerly_in_shared_memory_and_survives_a_reload():
    models = _shared_models()
    opt = SharedAdam(models.parameters()).share_memory()
    assert opt.is_shared() and len(opt.state) == len(list(models.parameters()))
    assert all(isinstance(s["step"], torch.Tensor) for s in opt.state.values())
    buffer = io.BytesIO()
    torch.save(opt.state_dict(), buffer)  # as a checkpoint does
    buffer.seek(0)
    fresh = SharedAdam(models.parameters())
    fresh.load_state_dict(torch.load(buffer, weights_only=True))
    assert not fresh.is_shared()  # loaded state is new tensors: share again after loading
    assert fresh.share_memory().is_shared()


def test_parameters_without_a_gradient_are_left_alone():
    models = _shared_models()
    opt = SharedAdam(models.parameters(), lr=0.1).share_memory()
    before = models.head("b").fc.weight.clone()
    models.head("a").fc.weight.grad = torch.ones_like(models.head("a").fc.weight)
    opt.step()
    assert torch.equal(models.head("b").fc.weight, before)
    assert int(opt.state[models.head("b").fc.weight]["step"]) == 0
    assert int(opt.state[models.head("a").fc.weight]["step"]) == 1


def test_explicit_push_applies_every_update_even_with_set_to_none_zero_grad():
    shared = _shared_models()
    opt = SharedAdam(shared.parameters(), lr=0.1).share_memory()
    local = RegionModels(shared.config, ["a"])
    local_parts, shared_parts = local.region_modules("a"), shared.region_modules("a")
    weight = shared.encoder.fc.weight
    seen = [weight.clone()]
    for _ in range(3):
        pull_parameters(local_parts, shared_parts)
        assert torch.equal(local.encoder.fc.weight, weight)
        local.zero_grad(set_to_none=True)  # torch ≥ 2.0's default: the aliasing trick would break here
        local.encoder.fc.weight.sum().backward()
        push_gradients(local_parts, shared_parts)
        assert shared.encoder.fc.weight.grad is local.encoder.fc.weight.grad
        opt.step()
        clear_gradients(shared_parts)
        assert shared.encoder.fc.weight.grad is None
        seen.append(weight.clone())
    for before, after in zip(seen, seen[1:]):
        assert not torch.equal(before, after)  # each of the three updates moved the shared weights
    with pytest.raises(RuntimeError, match="does not hold"):
        opt.check_parameters(local.parameters())


# -------------------------------------------------------------------------------------------- across processes
def _write_encoder(models, value, written):
    with torch.no_grad():
        models.encoder.fc.weight[0, 0] = value
    written.set()


def _read_encoder(models, written, out):
    written.wait(TIMEOUT)
    out.put(float(models.encoder.fc.weight[0, 0]))


def _step_in_worker(models, optimizer, done):
    torch.set_num_threads(1)
    optimizer.check_parameters(models.parameters())
    models.encoder.fc.weight.grad = torch.ones_like(models.encoder.fc.weight)
    optimizer.step()
    done.set()


def _run(target, *args):
    p = SPAWN.Process(target=target, args=args, daemon=True)
    p.start()
    return p


def test_the_encoder_is_one_copy_seen_by_every_process():
    models = _shared_models()
    assert all(p.is_shared() for p in models.parameters())
    written, out = SPAWN.Event(), SPAWN.Queue()
    reader = _run(_read_encoder, models, written, out)  # another worker process
    writer = _run(_write_encoder, models, 42.0, written)
    assert out.get(timeout=TIMEOUT) == 42.0  # the reader process saw the writer's change
    for p in (writer, reader):
        p.join(TIMEOUT)
        assert p.exitcode == 0
    assert models.encoder.fc.weight[0, 0].item() == 42.0  # and so does the main process
    local = RegionModels(models.config, ["b"])
    pull_parameters(local.region_modules("b"), models.region_modules("b"))
    assert local.encoder.fc.weight[0, 0].item() == 42.0  # as would region b's next rollout


def test_optimizer_state_is_shared_with_worker_processes():
    models = _shared_models()
    optimizer = SharedAdam(models.parameters(), lr=0.01).share_memory()
    weight = models.encoder.fc.weight
    before = weight.clone()
    for _ in range(2):  # two workers, one after the other, each one step
        done = SPAWN.Event()
        p = _run(_step_in_worker, models, optimizer, done)
        assert done.wait(TIMEOUT)
        p.join(TIMEOUT)
        assert p.exitcode == 0
    state = optimizer.state[weight]
    assert int(state["step"]) == 2  # both workers' steps counted in the main process's state
    assert torch.allclose(state["exp_avg"], torch.full_like(weight, 0.1 * 0.9 + 0.1))  # β₁·m₁ + (1 − β₁)·g
    assert torch.allclose(weight, before - 0.02, atol=1e-5)  # two Adam steps of lr each on a constant gradient
