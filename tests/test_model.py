"""The local region model: shapes at every resolution, the inference API, FLOPs."""

import math

import numpy as np
import pytest
import torch

from distnav.errors import DistnavError
from distnav.model import ModelConfig, RegionModels, count_flops, goal_features, images_to_tensor


@pytest.mark.parametrize("resolution, target", [(32, 32), (64, 32), (128, 32), (256, 32), (96, 32), (16, 16)])
def test_shapes_at_every_resolution(resolution, target):
    models = RegionModels(ModelConfig(resolution=resolution), ["a", "b"])
    images = np.random.default_rng(0).integers(0, 256, (5, resolution, resolution, 3), dtype=np.uint8)
    emb = models.embed(images)
    assert emb.shape == (5, 256) and emb.dtype == torch.float32
    logits, value, (h, c) = models.act("b", emb, np.zeros((5, 3), np.float32), models.initial_hidden(5))
    assert logits.shape == (5, 3) and value.shape == (5,) and h.shape == c.shape == (5, 256)
    frame = models.reconstruct(emb, torch.zeros(5, 3)).detach()
    assert frame.shape == (5, 3, target, target)
    assert float(frame.min()) >= 0.0 and float(frame.max()) <= 1.0


def test_embed_takes_arrays_and_tensors_alike():
    models = RegionModels(ModelConfig(resolution=32), ["a"])
    images = np.random.default_rng(1).integers(0, 256, (2, 32, 32, 3), dtype=np.uint8)
    with torch.no_grad():
        assert torch.equal(models.embed(images), models.embed(torch.from_numpy(images)))
    x = images_to_tensor(images)
    assert x.shape == (2, 3, 32, 32) and float(x.max()) <= 1.0
    with pytest.raises(ValueError):
        images_to_tensor(images[0])


def test_one_encoder_and_decoder_for_all_regions_and_heads_of_their_own():
    models = RegionModels(ModelConfig(resolution=32), ["a", "b", "c"])
    assert models.region_names == ["a", "b", "c"]
    assert models.region_modules("a")[:2] == models.region_modules("c")[:2] == [models.encoder, models.decoder]
    assert models.head("a") is not models.head("b")
    with pytest.raises(DistnavError, match="no region model named 'x'"):
        models.head("x")


def test_without_the_auxiliary_task_there_is_no_decoder():
    models = RegionModels(ModelConfig(resolution=32, aux=False), ["a"])
    assert models.decoder is None and models.shared_modules() == [models.encoder]
    with pytest.raises(RuntimeError):
        models.reconstruct(torch.zeros(1, 256), torch.zeros(1, 3))


def test_goal_features_scale_coordinates_and_encode_the_heading_as_cos_sin():
    f = goal_features(torch.tensor([[5.0, -2.0, math.pi / 2]]), 10.0)
    assert torch.allclose(f, torch.tensor([[0.5, -0.2, 0.0, 1.0]]), atol=1e-6)


def test_lstm_state_changes_the_policy_and_initial_hidden_is_zero():
    models = RegionModels(ModelConfig(resolution=32), ["a"])
    h, c = models.initial_hidden(3)
    assert not h.any() and not c.any()
    emb = torch.rand(3, 256)
    goal = torch.zeros(3, 3)
    with torch.no_grad():
        _, v1, hidden = models.act("a", emb, goal, (h, c))
        _, v2, _ = models.act("a", emb, goal, hidden)
    assert not torch.equal(v1, v2)


def test_a_head_with_head_last_action_reads_the_last_action_and_the_others_ignore_it():
    torch.manual_seed(0)
    emb, goal = torch.rand(2, 256), torch.zeros(2, 3)
    blocked, moved = torch.zeros(2, 3), torch.tensor([[0.4, 0.0, 0.0]] * 2)
    with torch.no_grad():
        reads = RegionModels(ModelConfig(resolution=32, head_last_action=True), ["a"])
        hidden = reads.initial_hidden(2)
        after_block = reads.act("a", emb, goal, hidden, blocked)[0]
        assert torch.equal(reads.act("a", emb, goal, hidden)[0], after_block)  # None reads as zeros
        assert not torch.allclose(reads.act("a", emb, goal, hidden, moved)[0], after_block)
        plain = RegionModels(ModelConfig(resolution=32, head_last_action=False), ["a"])
        hidden = plain.initial_hidden(2)
        assert torch.equal(plain.act("a", emb, goal, hidden, moved)[0], plain.act("a", emb, goal, hidden)[0])


@pytest.mark.parametrize("ends", [[], [2], [0, 3, 6], [6]])
def test_a_head_over_a_sequence_gives_the_steps_own_outputs_and_gradients(ends):
    # T steps of B episodes at once (PPO's replay) against T calls of forward, the state zeroed after each end:
    # none, one inside, several (one at the first step), one at the last step. Env 1 ends at ``ends``, env 0 never.
    torch.manual_seed(0)
    T, B = 7, 2
    head = RegionModels(ModelConfig(resolution=32, goal_frame="robot", goal_format="polar", head_last_action=True),
                        ["a"]).head("a")
    emb, goals, last, poses = torch.rand(T, B, 256), torch.rand(T, B, 3), torch.rand(T, B, 3), torch.rand(T, B, 3)
    keep = torch.ones(T, B)
    keep[ends, 1] = 0.0
    hidden = (torch.rand(B, 256), torch.rand(B, 256))
    logits, values = head.sequence(emb, goals, hidden, last, poses, keep)
    (logits.sum() + values.sum()).backward()
    fused = [p.grad.clone() for p in head.parameters()]
    head.zero_grad()
    h, c, steps = hidden[0], hidden[1], []
    for t in range(T):
        step_logits, step_value, (h, c) = head(emb[t], goals[t], (h, c), last[t], poses[t])
        steps.append((step_logits, step_value))
        h, c = h * keep[t].unsqueeze(1), c * keep[t].unsqueeze(1)
    assert torch.allclose(logits, torch.stack([s[0] for s in steps]), atol=1e-6)
    assert torch.allclose(values, torch.stack([s[1] for s in steps]), atol=1e-6)
    sum(s[0].sum() + s[1].sum() for s in steps).backward()
    for grad, p in zip(fused, head.parameters()):
        assert torch.allclose(grad, p.grad, atol=1e-5)


def test_flops_follow_the_layers():
    small = count_flops(RegionModels(ModelConfig(resolution=64), ["a"]))
    big = count_flops(RegionModels(ModelConfig(resolution=128), ["a"]))
    # 64²: patchify 3→32 (16², k4) + 32→32 (8², k3) + 32→64 (4², k3) + FC 1024→256.
    encoder_64 = 2 * (16 * 16 * 32 * 3 * 16 + 8 * 8 * 32 * 32 * 9 + 4 * 4 * 64 * 32 * 9 + 1024 * 256)
    assert small["encoder"] == encoder_64
    assert small["decoder"] == big["decoder"] and small["head"] == big["head"]
    assert 3 < big["encoder"] / small["encoder"] < 5  # four times the pixels
    head = 2 * (263 * 256 + 4 * 256 * 512 + 256 * 3 + 256)  # FC over embedding, goal (4) and last action (3)
    assert small["head"] == head
