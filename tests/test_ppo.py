"""``--algo ppo``: PPO's clipped surrogate inside the regional Hogwild workers — the loss against a hand-computed
case, the replay against the rollout it replays, the worker's update, bad options, a tiny run that learns."""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import time

import pytest
import torch

from conftest import SMALL_DECODER, run
from distnav.errors import ConfigError
from distnav.model import ModelConfig, RegionModels
from distnav.train.a3c import ppo_loss
from distnav.train_config import profile_config, train_options
from distnav.train.counters import RebalanceSignals, SharedCounters
from distnav.train.rollout import EnvBatch, replay
from distnav.train.shared_optim import SharedAdam
from distnav.train.trainer import train
from distnav.train.worker import WorkerSpec, make_envs, train_worker
from scenes import cached_tiny_task


def test_the_clipped_surrogate_matches_a_hand_computed_case():
    # Two steps of one env, two actions. Step 0: action 0 at p = 0.5 (logits equal), old p = 0.25 → ratio 2,
    # clipped to 1.2; step 1: action 1 at p = 0.5, old p = 0.5 → ratio 1.
    logits = torch.zeros(2, 1, 2, requires_grad=True)
    actions = torch.tensor([[0], [1]])
    old = torch.log(torch.tensor([[0.25], [0.5]]))
    values = torch.tensor([[1.0], [0.0]], requires_grad=True)
    advantages = torch.tensor([[3.0], [1.0]])  # normalised: mean 2, std 1 → +1, −1
    returns = torch.tensor([[2.0], [1.0]])
    terms = ppo_loss(logits, actions, old, values, advantages, returns, torch.tensor(0.5), clip=0.2,
                     value_coef=0.1, entropy_coef=0.01, aux_weight=1.0)
    # Step 0: min(2·1, 1.2·1) = 1.2; step 1: min(1·(−1), 1·(−1)) = −1 → policy = −(1.2 − 1)/2 = −0.1.
    assert terms.policy.item() == pytest.approx(-0.1)
    assert terms.value.item() == pytest.approx(0.5 * ((2 - 1) ** 2 + (1 - 0) ** 2) / 2)
    assert terms.entropy.item() == pytest.approx(math.log(2))
    assert terms.total.item() == pytest.approx(-0.1 + 0.1 * 0.5 - 0.01 * math.log(2) + 0.5)
    terms.total.backward()
    # The clipped step passes no policy gradient; the other one does.
    assert logits.grad[0, 0].abs().sum().item() == pytest.approx(0.01 * 0.0, abs=1e-6)  # entropy at its maximum
    assert logits.grad[1, 0].abs().sum().item() > 0.1


def test_a_ratio_inside_the_clip_range_is_the_policy_gradient_with_normalised_advantages():
    logits = torch.tensor([[[0.3, -0.2]], [[0.1, 0.4]], [[-0.5, 0.2]]])
    actions = torch.tensor([[0], [1], [1]])
    log_probs = torch.log_softmax(logits, -1).gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    advantages = torch.tensor([[1.0], [2.0], [6.0]])
    terms = ppo_loss(logits, actions, log_probs, torch.zeros(3, 1), advantages, torch.zeros(3, 1), torch.zeros(()),
                     0.2, 0.0, 0.0, 0.0)
    normalised = (advantages - 3.0) / torch.tensor([1.0, 2.0, 6.0]).std(unbiased=False)
    assert terms.policy.item() == pytest.approx(-normalised.mean().item())  # ratio 1 everywhere: −E[Â] = 0
    assert terms.policy.item() == pytest.approx(0.0, abs=1e-6)


def test_without_normalisation_the_surrogate_takes_the_advantages_as_given():
    # The hand-computed case above, advantages 3 and 1 taken as they are: step 0 min(2·3, 1.2·3) = 3.6, step 1
    # min(1·1, 1·1) = 1 → policy = −(3.6 + 1)/2 = −2.3. Normalised, the same rollout gives −0.1.
    logits = torch.zeros(2, 1, 2)
    actions = torch.tensor([[0], [1]])
    old = torch.log(torch.tensor([[0.25], [0.5]]))
    advantages = torch.tensor([[3.0], [1.0]])
    args = (logits, actions, old, torch.zeros(2, 1), advantages, torch.zeros(2, 1), torch.zeros(()), 0.2, 0.0, 0.0, 0.0)
    assert ppo_loss(*args, normalise=False).policy.item() == pytest.approx(-2.3)
    assert ppo_loss(*args).policy.item() == pytest.approx(-0.1)
    # A rollout without a reward (all-equal returns, small critic errors) stays small; normalised it is ±1.
    # Its gradient: ∂policy/∂logit of the chosen action = −Â·(1 − p)/T = −Â/4 at p = ½.
    flat = torch.tensor([[1e-3], [-1e-3]])
    same = torch.log(torch.tensor([[0.5], [0.5]]))
    for normalise, step in [(False, 1e-3 / 4), (True, 1.0 / 4)]:
        leaf = torch.zeros(2, 1, 2, requires_grad=True)
        ppo_loss(leaf, actions, same, torch.zeros(2, 1), flat, torch.zeros(2, 1), torch.zeros(()), 0.2, 0.0, 0.0, 0.0,
                 normalise=normalise).policy.backward()
        assert leaf.grad[0, 0, 0].item() == pytest.approx(-step, rel=1e-4)


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return cached_tiny_task(tmp_path_factory.mktemp("ppo"))


def test_a_replayed_rollout_gives_the_logits_and_values_it_was_collected_with(task):
    task, _ = task
    cfg = profile_config("shaped", task="tiny", envs_per_worker=3, n_steps=8, max_episode_steps=5, precision="fp32")
    cfg = dataclasses.replace(cfg, model=ModelConfig(resolution=32))
    torch.manual_seed(0)
    model = RegionModels(cfg.model, ["room"])
    spec = WorkerSpec(0, "room", 0, "room", task, cfg, time.time())
    batch = EnvBatch(make_envs(spec), 1, model)
    sampler = torch.Generator().manual_seed(0)
    for _ in range(2):  # the second rollout starts from a carried-over LSTM state, mid-episode
        with torch.no_grad():
            rollout = batch.collect(model, "room", cfg.n_steps, sampler, lambda *a: None, True, keep_inputs=True)
    assert rollout.ended.any()  # episodes of 5 steps end inside 8: the LSTM state is zeroed after each end
    envs = torch.tensor([2, 0])
    logits, values, embeddings = replay(model, "room", rollout, envs)
    assert torch.allclose(logits, rollout.logits[:, envs], atol=1e-5)
    assert torch.allclose(values, rollout.values[:, envs], atol=1e-5)
    rows = (torch.arange(8).unsqueeze(1) * 3 + envs.unsqueeze(0)).reshape(-1)
    assert torch.allclose(embeddings, rollout.embeddings[rows], atol=1e-5)
    batch.close()


def test_a_ppo_worker_steps_the_shared_weights_epochs_times_minibatches_per_rollout(task):
    task, _ = task
    cfg = profile_config("shaped", task="tiny", envs_per_worker=4, n_steps=5, max_episode_steps=15, precision="fp32",
                         algo="ppo", ppo_epochs=3, ppo_minibatches=2, seed=3)
    cfg = dataclasses.replace(cfg, model=ModelConfig(resolution=32))
    assert cfg.gae_lambda == 0.95  # PPO's usual λ, unless given
    torch.manual_seed(0)
    models = RegionModels(cfg.model, ["room"])
    optimizer = SharedAdam(models.parameters(), lr=cfg.lr)
    ctx = mp.get_context("spawn")
    messages: list[tuple] = []
    done = lambda: sum(1 for m in messages if m[0] == "update") >= 2  # noqa: E731
    before = [p.detach().clone() for p in models.parameters()]
    train_worker(WorkerSpec(0, "room", 0, "room", task, cfg, time.time()), models, optimizer, SharedCounters(ctx, 1, 1),
                 messages.append, done, RebalanceSignals(ctx, 1, 1))
    updates = [m[1] for m in messages if m[0] == "update"]
    assert [u["frames"] for u in updates] == [20, 40]  # frames counted once a rollout
    steps = optimizer.state[next(iter(models.encoder.parameters()))]["step"]
    assert int(steps) == 2 * 3 * 2  # rollouts × epochs × minibatches
    assert any(not torch.equal(a, b) for a, b in zip(before, models.parameters()))
    assert all(math.isfinite(u["loss"]) for u in updates)


def test_ppo_options_out_of_range_are_one_line_and_unknown_algos_are_refused(task, tmp_path):
    _, path = task
    with pytest.raises(ConfigError, match="algo: 'sac' is not one of 'a3c', 'ppo'"):
        profile_config("shaped", algo="sac")
    for option, value, message in [("--ppo-clip", "0", "ppo_clip: must be in (0, 1), got 0.0"),
                                   ("--ppo-clip", "nan", "ppo_clip: must be in (0, 1)"),
                                   ("--ppo-epochs", "0", "ppo_epochs: must be at least 1, got 0"),
                                   ("--ppo-minibatches", "17", "ppo_minibatches: must be at most envs_per_worker (16)")]:
        code, out = run("train", "--task", path, "--algo", "ppo", option, value, "--out", tmp_path / "run")
        lines = out.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], out
    # An any-goal run's default PPO splits 8 environments into 4 minibatches: fewer environments say what to give.
    code, out = run("train", "--task", path, "--goals", "any", "--envs-per-worker", "2", "--out", tmp_path / "run")
    assert code == 2 and "ppo_minibatches: must be at most envs_per_worker (2): give --ppo-minibatches 2" in out, out
    profile_config("shaped", envs_per_worker=1).validate()  # A3C has no minibatches to refuse
    code, out = run("train", "--task", path, "--algo", "sac", "--out", tmp_path / "run")
    assert code == 2 and "--algo" in out and "'sac' is not one of" in out, out
    assert not (tmp_path / "run").exists()
    assert train_options(profile_config("shaped", algo="ppo")) == ["--algo ppo"]
    assert train_options(profile_config("shaped", algo="ppo", gae_lambda=1.0)) == ["--algo ppo", "--gae-lambda 1.0"]


@pytest.mark.slow
def test_a_tiny_room_is_learned_with_ppo_within_a_frame_budget(task, tmp_path):
    _, path = task
    cfg = profile_config("paper", task=str(path), out=str(tmp_path / "run"), envs_per_worker=4, n_steps=10,
                         max_episode_steps=15, progress_interval=60.0, tensorboard=False, precision="fp32",
                         algo="ppo", ppo_epochs=2, ppo_minibatches=1, max_frames=16_000, validate_every=1_000,
                         handoff_episodes=8, stop_handoffs=0.85, stop_window=2, **SMALL_DECODER)
    result = train(cfg)
    # Learnt (7 of the 8 validation episodes, twice in a row) before the budget: the run stopped on it. Seeds 0–2
    # stopped at 14,080, 8,080 and 13,040 frames (a change of summation order, as the replay's fused LSTM made,
    # changes the walk: hence the budget's margin).
    assert result.status == "budget" and "every handoff ≥ 85%" in result.reason, result.summary()
    assert result.frames < 16_000
