"""The A3C maths against plain reference loops: GAE, bootstrapping, the loss terms; the config's small parsers."""

import math
import random

import pytest
import torch

from distnav.errors import ConfigError
from distnav.train.a3c import a3c_loss, gae, next_state_values, reconstruction_loss
from distnav.config import field_docs
from distnav.train_config import TrainConfig, format_duration, parse_duration, train_options


def reference_gae(rewards, values, last_value, terminated, truncated, truncated_values, gamma, lam):
    """GAE written the slow, obvious way: one environment, one step at a time, plain floats."""
    T = len(rewards)
    advantages = [0.0] * T
    running = 0.0
    for t in reversed(range(T)):
        if terminated[t]:
            next_value, running = 0.0, 0.0
        elif truncated[t]:
            next_value, running = truncated_values[t], 0.0
        else:
            next_value = values[t + 1] if t + 1 < T else last_value
        delta = rewards[t] + gamma * next_value - values[t]
        running = delta + gamma * lam * running
        advantages[t] = running
    return advantages


@pytest.mark.parametrize("gamma, lam", [(0.99, 0.95), (0.9, 1.0), (0.99, 0.0)])
def test_gae_matches_a_plain_reference_loop(gamma, lam):
    rng = random.Random(0)
    T, B = 17, 6
    rewards = torch.randn(T, B)
    values = torch.randn(T, B)
    last_value = torch.randn(B)
    truncated_values = torch.randn(T, B)
    ends = torch.tensor([[rng.random() < 0.2 for _ in range(B)] for _ in range(T)])
    terminated = ends & torch.tensor([[rng.random() < 0.5 for _ in range(B)] for _ in range(T)])
    truncated = ends & ~terminated
    nxt = next_state_values(values, last_value, truncated_values, ends)
    adv, ret = gae(rewards, values, nxt, terminated, ends, gamma, lam)
    for b in range(B):
        expected = reference_gae(
            rewards[:, b].tolist(), values[:, b].tolist(), float(last_value[b]), terminated[:, b].tolist(),
            truncated[:, b].tolist(), truncated_values[:, b].tolist(), gamma, lam,
        )
        assert adv[:, b].tolist() == pytest.approx(expected, abs=1e-5)
    assert torch.allclose(ret, adv + values)


def test_truncation_bootstraps_from_the_value_and_termination_does_not():
    rewards = torch.tensor([[1.0, 1.0]])
    values = torch.tensor([[0.5, 0.5]])
    stopped_value = torch.tensor([[4.0, 4.0]])
    ended = torch.tensor([[True, True]])
    terminated = torch.tensor([[True, False]])  # env 0 reached its target, env 1 was truncated
    nxt = next_state_values(values, torch.tensor([100.0, 100.0]), stopped_value, ended)
    adv, ret = gae(rewards, values, nxt, terminated, ended, gamma=0.9, lam=1.0)
    assert adv[0, 0].item() == pytest.approx(1.0 - 0.5)
    assert adv[0, 1].item() == pytest.approx(1.0 + 0.9 * 4.0 - 0.5)
    assert ret[0].tolist() == pytest.approx([1.0, 1.0 + 0.9 * 4.0])


def test_an_unfinished_rollout_bootstraps_from_the_last_value_and_episodes_do_not_leak():
    # One env: steps 0, 1 in episode 1 (ends terminated at 1), step 2 in episode 2, cut by the rollout.
    rewards = torch.tensor([[0.0], [10.0], [0.0]])
    values = torch.zeros(3, 1)
    ended = torch.tensor([[False], [True], [False]])
    nxt = next_state_values(values, torch.tensor([7.0]), torch.zeros(3, 1), ended)
    adv, _ = gae(rewards, values, nxt, ended, ended, gamma=0.5, lam=1.0)
    assert adv[:, 0].tolist() == pytest.approx([5.0, 10.0, 3.5])  # 7 × 0.5 never reaches episode 1


def test_lambda_one_gives_discounted_n_step_returns():
    T = 5
    rewards = torch.arange(1.0, T + 1).unsqueeze(1)
    values = torch.randn(T, 1)
    none = torch.zeros(T, 1, dtype=torch.bool)
    nxt = next_state_values(values, torch.tensor([2.0]), torch.zeros(T, 1), none)
    _, ret = gae(rewards, values, nxt, none, none, gamma=0.9, lam=1.0)
    expected = sum(0.9**k * (k + 1) for k in range(T)) + 0.9**T * 2.0
    assert ret[0, 0].item() == pytest.approx(expected, rel=1e-5)


def test_loss_terms():
    logits = torch.zeros(2, 3, 3, requires_grad=True)  # uniform policy
    values = torch.tensor([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]], requires_grad=True)
    actions = torch.zeros(2, 3, dtype=torch.long)
    advantages = torch.ones(2, 3)
    returns = values.detach() + 2.0
    loss = a3c_loss(logits, actions, values, advantages, returns, torch.tensor(0.25), 0.5, 0.01, 2.0)
    assert loss.entropy.item() == pytest.approx(math.log(3))
    assert loss.policy.item() == pytest.approx(math.log(3))  # −log(1/3) × A = 1
    assert loss.value.item() == pytest.approx(0.5 * 4.0)
    assert loss.total.item() == pytest.approx(math.log(3) + 0.5 * 2.0 - 0.01 * math.log(3) + 2.0 * 0.25)
    loss.policy.backward()
    # d(−log softmax(a=0))/d logits = softmax − onehot, averaged over the 6 steps.
    assert logits.grad[0, 0].tolist() == pytest.approx([(1 / 3 - 1) / 6, 1 / 18, 1 / 18])


def test_reconstruction_loss_ignores_steps_without_a_previous_frame():
    predicted = torch.zeros(3, 3, 4, 4)
    target = torch.stack([torch.ones(3, 4, 4), torch.full((3, 4, 4), 0.5), torch.full((3, 4, 4), 9.0)])
    valid = torch.tensor([True, True, False])
    assert reconstruction_loss(predicted, target, valid).item() == pytest.approx((1.0 + 0.25) / 2)
    assert reconstruction_loss(predicted, target, torch.zeros(3, dtype=torch.bool)).item() == 0.0


def test_durations():
    assert parse_duration("30m") == 1800 and parse_duration("2h") == 7200 and parse_duration("90s") == 90
    assert parse_duration("1h30m") == 5400 and parse_duration("1.5h") == 5400 and parse_duration("45") == 45
    for bad in ("soon", "10x", "", "0", "m"):
        with pytest.raises(ConfigError):
            parse_duration(bad)
    assert format_duration(3725) == "1h02m" and format_duration(725) == "12m05s" and format_duration(42) == "42s"


def test_train_config_validates_and_documents_every_field():
    docs = field_docs(TrainConfig)
    import dataclasses

    assert {f.name for f in dataclasses.fields(TrainConfig)} <= set(docs)
    with pytest.raises(ConfigError, match="gamma"):
        TrainConfig(gamma=1.5).validate("train")
    with pytest.raises(ConfigError, match="time_budget"):
        TrainConfig(time_budget="later").validate("train")
    with pytest.raises(ConfigError, match="envs_per_worker"):
        TrainConfig(envs_per_worker=0).validate("train")
    assert TrainConfig().with_default_budget().episodes == 1200
    assert TrainConfig(max_frames=10).with_default_budget().episodes is None
    assert TrainConfig(regions="none").method == "a3c"
    cfg = TrainConfig()
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, aux=False))
    assert cfg.method == "regional-noaux"
    assert TrainConfig(optimizer="rmsprop").optimizer_eps == 0.1


def test_the_entropy_weight_falls_on_a_straight_line_to_entropy_final_at_the_budget():
    from distnav.train_config import profile_config

    constant = profile_config("shaped", max_frames=1000)
    assert [constant.entropy_weight(f) for f in (0, 500, 5000)] == [0.01, 0.01, 0.01]  # the paper's: constant
    falling = profile_config("shaped", max_frames=1000, entropy_coef=0.02, entropy_final=0.0)
    assert [falling.entropy_weight(f) for f in (0, 250, 1000, 2000)] == pytest.approx([0.02, 0.015, 0.0, 0.0])
    assert "--entropy-final 0.0" in train_options(falling)


def test_a_runs_camera_beside_its_tasks_is_one_of_its_options():
    import dataclasses

    from distnav.config import load_task
    from distnav.runs import agent_options

    stock = load_task("1")
    wide = dataclasses.replace(stock, agent=dataclasses.replace(stock.agent, fov_deg=90.0, resolution=32))
    assert agent_options(wide, "1") == ["--fov-deg 90.0"]  # the image size is said apart
    assert agent_options(stock, "1") == [] and agent_options(wide, "no/such/task.yaml") == []
