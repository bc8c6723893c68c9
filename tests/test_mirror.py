"""``--mirror-weight``: the mirror-symmetry loss of PPO's replayed steps — the loss against a hand-computed case,
the reflection against the robot-frame goal it mirrors, the mirrored replay's inputs, the worker's update with
it, and the options it refuses."""

from __future__ import annotations

import dataclasses
import math
import multiprocessing as mp
import time

import numpy as np
import pytest
import torch

from conftest import run
from distnav.model import ModelConfig, RegionModels, robot_frame
from distnav.train.a3c import mirror_loss
from distnav.train.counters import RebalanceSignals, SharedCounters
from distnav.train.rollout import MIRRORED_ACTIONS, EnvBatch, RolloutInputs, reflect, replay, replay_and_mirror
from distnav.train.shared_optim import SharedAdam
from distnav.train import worker
from distnav.train.worker import WorkerSpec, make_envs, ppo_update, train_worker
from distnav.train_config import profile_config, train_options
from distnav.world.grid import FORWARD, LEFT, RIGHT
from scenes import cached_tiny_task


def test_the_mirror_loss_matches_a_hand_computed_case():
    assert MIRRORED_ACTIONS[FORWARD] == FORWARD and MIRRORED_ACTIONS[LEFT] == RIGHT and MIRRORED_ACTIONS[RIGHT] == LEFT
    ln2 = math.log(2.0)
    logits = torch.tensor([[0.0, ln2, 0.0]])  # π(s) = (¼, ½, ¼): left preferred; mirrored (¼, ¼, ½)
    symmetric = torch.tensor([[0.0, 0.0, ln2]])  # π(mirror(s)) prefers right: the mirror image, KL 0
    assert mirror_loss(logits, symmetric, MIRRORED_ACTIONS).item() == pytest.approx(0.0, abs=1e-7)
    # The same preference in the mirror image: KL((¼, ¼, ½) ‖ (¼, ½, ¼)) = ¼ ln ½ + ½ ln 2 = ln 2 / 4.
    assert mirror_loss(logits, logits.clone(), MIRRORED_ACTIONS).item() == pytest.approx(ln2 / 4, rel=1e-6)
    leaf = logits.clone().requires_grad_()
    mirror_loss(leaf, logits.clone(), MIRRORED_ACTIONS).backward()
    assert leaf.grad is not None and leaf.grad.abs().sum() > 0  # both sides learn, as in Yu et al.


def test_a_goal_and_a_pose_reflected_together_give_the_robot_frame_goal_reflected():
    rng = np.random.default_rng(0)
    goal, pose = (torch.from_numpy(rng.uniform(-5, 5, (64, 3))).float() for _ in range(2))
    mirrored = robot_frame(reflect(goal), reflect(pose))
    plain = robot_frame(goal, pose)
    assert torch.allclose(mirrored[:, 0], plain[:, 0], atol=1e-5)  # ahead stays ahead
    assert torch.allclose(mirrored[:, 1], -plain[:, 1], atol=1e-5)  # left becomes right
    assert torch.allclose(mirrored[:, 2], -plain[:, 2], atol=1e-5)


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return cached_tiny_task(tmp_path_factory.mktemp("mirror"))


def any_goal_config(**options):
    given = dict(goals="any", envs_per_worker=4, n_steps=5, max_episode_steps=15, precision="fp32", algo="ppo",
                 ppo_epochs=1, ppo_minibatches=2, seed=3)
    cfg = profile_config("shaped", task="tiny", **(given | options))  # what a test gives wins
    return dataclasses.replace(cfg, model=ModelConfig(resolution=32, aux=False, goal_frame="robot", goal_format="polar"))


def test_the_mirrored_replay_is_the_replay_of_the_images_flipped_and_the_poses_reflected(task):
    task, _ = task
    cfg = any_goal_config()
    torch.manual_seed(0)
    model = RegionModels(cfg.model, ["room"])
    batch = EnvBatch(make_envs(WorkerSpec(0, "room", 0, "room", task, cfg, time.time())), 1, model)
    with torch.no_grad():
        rollout = batch.collect(model, "room", cfg.n_steps, torch.Generator().manual_seed(0), lambda *a: None, True,
                                keep_inputs=True)
    batch.close()
    inputs = rollout.inputs
    sign = torch.tensor([1.0, -1.0, -1.0])
    by_hand = dataclasses.replace(rollout, inputs=RolloutInputs(
        torch.from_numpy(inputs.images.numpy()[..., ::-1, :].copy()), inputs.goals * sign, inputs.last_actions * sign,
        inputs.poses * sign, inputs.hidden))
    envs = torch.tensor([3, 1])
    with torch.no_grad():
        mirrored = replay(model, "room", rollout, envs, mirror=True)
        expected = replay(model, "room", by_hand, envs)
        plain = replay(model, "room", rollout, envs)
    assert torch.allclose(mirrored[0], expected[0], atol=1e-5) and torch.allclose(mirrored[1], expected[1], atol=1e-5)
    assert not torch.allclose(mirrored[0], plain[0], atol=1e-4)  # an untrained head is not symmetric
    with torch.no_grad():
        both, mirrored_beside = replay_and_mirror(model, "room", rollout, envs)  # one pass over both sides
    for got, want in zip(both, plain):
        assert torch.allclose(got, want, atol=1e-5)
    assert torch.allclose(mirrored_beside, mirrored[0], atol=1e-5)


def test_mirror_epochs_puts_the_mirror_loss_in_the_first_epochs_only(task, monkeypatch):
    task, _ = task
    cfg = any_goal_config(ppo_epochs=3, mirror_weight=1.0, mirror_epochs=2)
    torch.manual_seed(0)
    local, shared = RegionModels(cfg.model, ["room"]), RegionModels(cfg.model, ["room"])
    shared.load_state_dict(local.state_dict())
    batch = EnvBatch(make_envs(WorkerSpec(0, "room", 0, "room", task, cfg, time.time())), 1, local)
    with torch.no_grad():
        rollout = batch.collect(local, "room", cfg.n_steps, torch.Generator().manual_seed(0), lambda *a: None,
                                cfg.model.aux, keep_inputs=True)
    batch.close()
    mirrored: list[bool] = []  # each replay of the update: mirrored or not

    def counted(*args, mirror=False):
        mirrored.append(mirror)
        return replay(*args, mirror=mirror)

    def counted_both(*args):
        mirrored.extend([False, True])
        return replay_and_mirror(*args)

    monkeypatch.setattr(worker, "replay", counted)
    monkeypatch.setattr(worker, "replay_and_mirror", counted_both)
    ppo_update(local, local.region_modules("room"), shared.region_modules("room"),
               SharedAdam(shared.parameters(), lr=cfg.lr), rollout, "room", cfg, torch.Generator().manual_seed(0))
    assert mirrored == [False, True] * 4 + [False] * 2  # 2 minibatches an epoch; the third epoch has no mirror


def updated(task, cfg) -> list[torch.Tensor]:
    torch.manual_seed(0)
    models = RegionModels(cfg.model, ["room"])
    optimizer = SharedAdam(models.parameters(), lr=cfg.lr)
    ctx = mp.get_context("spawn")
    messages: list[tuple] = []
    done = lambda: sum(1 for m in messages if m[0] == "update") >= 1  # noqa: E731
    train_worker(WorkerSpec(0, "room", 0, "room", task, cfg, time.time()), models, optimizer, SharedCounters(ctx, 1, 1),
                 messages.append, done, RebalanceSignals(ctx, 1, 1))
    assert all(math.isfinite(m[1]["loss"]) for m in messages if m[0] == "update")
    return [p.detach().clone() for p in models.parameters()]


def test_the_mirror_loss_changes_a_ppo_workers_update_and_weight_0_leaves_it_as_it_was(task):
    task, _ = task
    plain, again, mirrored = (updated(task, any_goal_config(mirror_weight=w)) for w in (0.0, 0.0, 1.0))
    assert all(torch.equal(a, b) for a, b in zip(plain, again))  # the same seed: the same update
    assert any(not torch.equal(a, b) for a, b in zip(plain, mirrored))
    named = set(train_options(any_goal_config(mirror_weight=0.5))) - set(train_options(any_goal_config()))
    assert named == {"--mirror-weight 0.5"}  # an evaluated run's record names it


def test_an_any_goal_ppo_run_mirrors_by_default_where_its_goal_has_a_mirror_image():
    assert profile_config("shaped", goals="any").mirror_weight == 1.0
    assert train_options(profile_config("shaped", goals="any")) == []
    assert train_options(profile_config("shaped", goals="any", mirror_weight=0.0)) == ["--mirror-weight 0.0"]
    in_the_building = profile_config("shaped", goals="any", **{"model.goal_frame": "global"})
    in_the_building.validate()  # no mirror image, so no mirror by default (a weight given is refused)
    assert in_the_building.mirror_weight == 0.0 and "--goal-frame global" in train_options(in_the_building)
    assert not any(option.startswith("--mirror") for option in train_options(in_the_building))
    assert profile_config("shaped", goals="any", algo="a3c").mirror_weight == 0.0  # A3C keeps no steps to replay
    assert profile_config("shaped", goals="task", algo="ppo").mirror_weight == 0.0  # a route run: the paper's frame


def test_mirror_options_it_cannot_take_are_one_line_naming_the_option(task, tmp_path):
    _, path = task
    for options, message in [(["--goals", "any", "--mirror-weight", "-1"], "mirror_weight: must be finite and not negative"),
                             (["--goals", "any", "--algo", "a3c", "--mirror-weight", "1"], "give --algo ppo"),
                             (["--algo", "ppo", "--mirror-weight", "1"], "it needs the robot's goal frame"),
                             (["--goals", "any", "--mirror-weight", "0", "--mirror-epochs", "2"],
                              "mirror_epochs: says which epochs carry the mirror loss; give --mirror-weight too"),
                             (["--goals", "any", "--mirror-weight", "1", "--mirror-epochs", "0"],
                              "mirror_epochs: must be at least 1, got 0"),
                             (["--goals", "any", "--mirror-weight", "1", "--mirror-epochs", "5"],
                              "mirror_epochs: must be at most ppo_epochs (4), got 5")]:
        code, out = run("train", "--task", path, *options, "--out", tmp_path / "run")
        lines = out.strip().splitlines()
        assert code == 2 and len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0], out
    assert not (tmp_path / "run").exists()
