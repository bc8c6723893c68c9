"""``--after-hit turn``: no forward right after a forward that moved the robot nowhere — the rule on the odometry,
the navigators (the training stack's and the runtime's core), the rollout and its replay, the handoff validation,
the options that set it, and the bad values they refuse."""

from __future__ import annotations

import dataclasses
import time

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from conftest import assert_error, run
from distnav_runtime.errors import ConfigError
from distnav.model import ModelConfig, RegionModels
from distnav.nav.navigator import Navigator
from distnav.nav.settings import EvaluationSettings
from distnav.train.rollout import EnvBatch, replay
from distnav.train.worker import WorkerSpec, make_envs
from distnav.train_config import profile_config, train_options
from distnav.world.grid import FORWARD, LEFT, RIGHT
from distnav_runtime.rules import MASKED_LOGIT, STUCK_METRES, blocked_forward
from scenes import cached_tiny_task

RES = 16
GOAL = np.array([5.4, 1.4, 0.0], np.float32)
STILL = np.zeros(3, np.float32)


def test_only_a_move_to_nowhere_after_a_step_reads_as_a_blocked_forward():
    moved = np.array([[0.0, 0.0, 0.0],                      # a blocked forward (or a reset)
                      [0.4, 0.0, 0.0],                      # a forward
                      [0.0, 0.0, np.pi / 2],                # a turn
                      [STUCK_METRES / 2, 0.0, 0.001],       # contact with a little odometry noise
                      [0.05, 0.0, 0.0]])                    # a forward stopped at contact after 5 cm
    assert blocked_forward(moved, np.ones(5, bool)).tolist() == [True, False, False, True, False]
    assert not blocked_forward(moved, np.zeros(5, bool)).any()  # right after a reset the odometry reads zeros too


@pytest.fixture()
def forward_model():
    """One head that all but always goes forward (its actor's bias)."""
    torch.manual_seed(0)
    models = RegionModels(ModelConfig(resolution=RES, hidden_dim=32, embedding_dim=32), ["room"])
    with torch.no_grad():
        models.head("room").actor.bias.copy_(torch.tensor([8.0, 0.0, 1.0]))
    return models


def image(seed=0):
    return np.random.default_rng(seed).integers(0, 255, (RES, RES, 3), dtype=np.uint8)


@pytest.mark.parametrize("sample", [False, True])
def test_the_navigator_turns_after_a_blocked_forward_and_only_then(forward_model, sample):
    nav = Navigator(forward_model, sample=sample, mask_blocked=True)
    nav.reset()
    assert nav.act(image(0), GOAL) == FORWARD  # the first step reads zeros: nothing is masked
    assert nav.act(image(1), GOAL, last_action=STILL) in (LEFT, RIGHT)  # it met a wall: it must turn
    assert nav.logits[0, FORWARD] == MASKED_LOGIT
    assert nav.act(image(2), GOAL, last_action=(0.0, 0.0, -np.pi / 2)) == FORWARD  # turned: forward again
    assert nav.act(image(3), GOAL, last_action=(0.4, 0.0, 0.0)) == FORWARD
    plain = Navigator(forward_model, sample=sample)
    plain.reset()
    plain.act(image(0), GOAL)
    assert plain.act(image(1), GOAL, last_action=STILL) == FORWARD  # the paper's navigator pushes on


def test_a_batch_masks_each_robot_by_its_own_odometry(forward_model):
    nav = Navigator(forward_model, sample=False, mask_blocked=True)
    nav.reset(batch=3)
    images, goals = np.stack([image(i) for i in range(3)]), np.stack([GOAL] * 3)
    nav.act_batch(images, goals, last_actions=np.zeros((3, 3), np.float32))
    moved = np.array([[0.0, 0.0, 0.0], [0.4, 0.0, 0.0], [0.0, 0.0, 0.0]], np.float32)
    chosen = nav.act_batch(images[[0, 2]], goals[[0, 2]], rows=np.array([0, 2]), last_actions=moved[[0, 2]])
    assert all(a in (LEFT, RIGHT) for a in chosen) and nav.core.blocked.tolist() == [True, False, True]
    assert nav.act_batch(images[[1]], goals[[1]], rows=np.array([1]), last_actions=moved[[1]]).tolist() == [FORWARD]


def test_a_temperature_sharpens_the_sampled_policy_and_a_bad_one_is_refused(forward_model):
    with torch.no_grad():
        forward_model.head("room").actor.bias.copy_(torch.tensor([0.5, 0.0, 0.0]))
    counts = {}
    for temperature in (1.0, 0.25):
        nav = Navigator(forward_model, temperature=temperature, seed=1)
        nav.reset(batch=400)
        counts[temperature] = int((nav.act_batch(np.stack([image(0)] * 400), np.stack([GOAL] * 400)) == FORWARD).sum())
    assert counts[0.25] > counts[1.0] + 60  # p(forward) ≈ 0.45 at 1, ≈ 0.76 at ¼
    for bad in (0.0, -1.0, float("nan")):
        with pytest.raises(ConfigError, match="--temperature"):
            EvaluationSettings(temperature=bad)
    with pytest.raises(ConfigError, match="--after-hit"):
        EvaluationSettings(after_hit="stop")


def test_the_evaluation_records_the_rule_and_the_temperature_only_when_given():
    plain = EvaluationSettings().recorded()
    assert "temperature" not in plain and "after_hit" not in plain  # what every committed result recorded
    given = EvaluationSettings(temperature=0.7, after_hit="turn").recorded()
    assert given["temperature"] == 0.7 and given["after_hit"] == "turn"


@pytest.fixture(scope="module")
def task(tmp_path_factory):
    return cached_tiny_task(tmp_path_factory.mktemp("afterhit"))


def test_a_rollout_masks_forward_after_a_blocked_one_and_its_replay_masks_the_same_steps(task):
    task, _ = task
    cfg = profile_config("shaped", task="tiny", goals="any", envs_per_worker=4, n_steps=24, max_episode_steps=60,
                         precision="fp32", algo="ppo", ppo_epochs=1, ppo_minibatches=2, seed=3, after_hit="turn")
    cfg = dataclasses.replace(cfg, model=ModelConfig(resolution=32, aux=False, goal_frame="robot", goal_format="polar"))
    torch.manual_seed(0)
    model = RegionModels(cfg.model, ["room"])
    with torch.no_grad():  # a head that walks into the walls
        model.head("room").actor.bias.copy_(torch.tensor([3.0, 0.0, 0.0]))
    batch = EnvBatch(make_envs(WorkerSpec(0, "room", 0, "room", task, cfg, time.time())), 1, model)
    with torch.no_grad():
        rollout = batch.collect(model, "room", cfg.n_steps, torch.Generator().manual_seed(0), lambda *a: None, False,
                                keep_inputs=True, mask_blocked=True)
    batch.close()
    blocked = rollout.blocked
    assert blocked is not None and blocked.any()  # the walls were met
    assert not (rollout.actions[blocked] == FORWARD).any()  # and never pushed into again
    assert (F.softmax(rollout.logits, -1)[blocked][:, FORWARD] == 0).all()
    assert torch.isfinite(F.log_softmax(rollout.logits, -1)).all()  # PPO's ratios and the entropy stay numbers
    envs = torch.arange(4)
    with torch.no_grad():
        logits, _, _ = replay(model, "room", rollout, envs)
        mirrored, _, _ = replay(model, "room", rollout, envs, mirror=True)
    assert torch.allclose(logits, rollout.logits, atol=1e-5)  # the replay masks the steps the rollout did
    assert (mirrored[blocked][:, FORWARD] == MASKED_LOGIT).all()


def test_the_rule_is_a_train_option_recorded_with_the_run_and_a_bad_value_is_one_line(tmp_path):
    cfg = profile_config("shaped", task="1", after_hit="turn")
    assert "--after-hit turn" in train_options(cfg)
    code, out = run("train", "--task", "1", "--after-hit", "bump", "--out", tmp_path / "r")
    assert code == 2 and "--after-hit" in out and "'bump' is not one of 'any', 'turn'" in out, out  # click's line
    assert_error(("evaluate", "--task", "1", "--temperature", "0", "--run", tmp_path), "--temperature")
    assert not (tmp_path / "r").exists()


def test_an_any_goal_run_turns_after_a_hit_by_default_and_a_run_saved_before_the_rule_does_not():
    from distnav.config import from_dict, to_dict
    from distnav.train_config import TrainConfig

    assert profile_config("shaped", goals="any").after_hit == "turn"
    assert profile_config("shaped").after_hit == "any"  # a route run: the paper's
    assert train_options(profile_config("shaped", goals="any")) == []
    assert train_options(profile_config("shaped", goals="any", after_hit="any")) == ["--after-hit any"]
    saved = to_dict(profile_config("shaped", goals="any"))
    del saved["after_hit"]  # a config.yaml written before the rule existed
    assert from_dict(TrainConfig, saved).after_hit == "any"  # its navigator acts as it always did
