"""Heads that read their goal in the robot's frame (``--goal-frame robot``): the transform, the navigator's
dead reckoning from the start pose and the odometry, and the trainer's rollouts giving the env's pose."""

import math

import numpy as np
import pytest
import torch

from distnav.config import ModelConfig
from distnav.env import NavEnv
from distnav.errors import ConfigError
from distnav.model import RegionModels, polar_features, robot_frame
from distnav.nav.navigator import Navigator
from tests.scenes import two_rooms, write_task

RES = 16


@pytest.fixture(scope="module")
def task_path(tmp_path_factory):
    return write_task(tmp_path_factory.mktemp("frame"), two_rooms())


def robot_models(seed: int = 0, goal_format: str = "polar") -> RegionModels:
    torch.manual_seed(seed)
    return RegionModels(ModelConfig(resolution=RES, hidden_dim=32, embedding_dim=32, goal_frame="robot",
                                    goal_format=goal_format), ["all"])


def test_robot_frame_puts_the_goal_where_the_robot_sees_it():
    pose = torch.tensor([[1.0, 2.0, math.pi / 2]])  # at (1, 2) facing +y
    ahead_left = torch.tensor([[0.0, 5.0, 0.0]])  # 3 m ahead, 1 m to the left
    assert robot_frame(ahead_left, pose)[0].tolist() == pytest.approx([3.0, 1.0, -math.pi / 2])
    assert robot_frame(pose, pose)[0].tolist() == pytest.approx([0.0, 0.0, 0.0])


def test_polar_features_are_distance_and_bearing():
    goal = torch.tensor([[3.0, 4.0, 0.0], [0.0, -2.0, math.pi], [0.0, 0.0, 0.0]])  # robot frame
    features = polar_features(goal, goal_scale=10.0)
    assert features[0].tolist() == pytest.approx([0.5, 0.6, 0.8, 1.0, 0.0])
    assert features[1].tolist() == pytest.approx([0.2, 0.0, -1.0, -1.0, 0.0], abs=1e-6)  # to the right, behind-facing
    assert features[2].tolist() == pytest.approx([0.0, 0.0, 0.0, 1.0, 0.0])  # at the goal: no bearing, no NaN
    with pytest.raises(ConfigError, match="goal_format.*robot"):
        ModelConfig(goal_frame="global", goal_format="polar").validate()
    with pytest.raises(ConfigError, match="goal_format"):
        ModelConfig(goal_format="spherical").validate()


@pytest.mark.parametrize("goal_format", ["polar", "cartesian"])
def test_a_robot_frame_head_reads_only_the_goal_relative_to_the_robot(goal_format):
    """Moving robot and goal together (a rotation and a shift of the building's frame) changes nothing."""
    models = robot_models(goal_format=goal_format)
    embedding = torch.randn(4, 32)
    hidden = models.initial_hidden(4)
    goal = torch.tensor([[3.0, 1.0, 0.0], [-2.0, 4.0, 1.0], [0.5, 0.5, 2.0], [7.0, -1.0, -1.0]])
    pose = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 0.5], [2.0, -1.0, 3.0], [0.0, 5.0, -2.0]])
    angle, shift = 0.7, torch.tensor([4.0, -3.0])
    rot = torch.tensor([[math.cos(angle), -math.sin(angle)], [math.sin(angle), math.cos(angle)]])

    def moved(p):
        return torch.cat([p[:, :2] @ rot.T + shift, p[:, 2:] + angle], 1)

    logits, value, _ = models.act("all", embedding, goal, hidden, pose=pose)
    logits2, value2, _ = models.act("all", embedding, moved(goal), hidden, pose=moved(pose))
    assert torch.allclose(logits, logits2, atol=1e-5) and torch.allclose(value, value2, atol=1e-5)
    other, _, _ = models.act("all", embedding, goal, hidden, pose=moved(pose))
    assert not torch.allclose(logits, other, atol=1e-5)  # the pose is read
    with pytest.raises(ValueError, match="pose"):
        models.act("all", embedding, goal, hidden)
    with pytest.raises(ConfigError, match="goal_frame"):
        ModelConfig(goal_frame="map").validate()


def test_the_navigator_dead_reckons_the_envs_pose_from_the_start_and_the_odometry(task_path):
    env = NavEnv(task_path, resolution=RES, start="random", max_episode_steps=400)
    obs, info = env.reset(seed=3)
    x, y, theta = info["pose"]
    nav = Navigator(robot_models(), sample=True, seed=1)
    nav.reset(start=(x, y, math.degrees(theta)))
    rng = np.random.default_rng(0)
    blocked = 0
    for step in range(300):
        nav.act(obs)  # integrates the odometry that led to this frame, then acts
        assert nav.pose[0, :2] == pytest.approx(info["pose"][:2], abs=1e-4)
        assert math.cos(nav.pose[0, 2] - info["pose"][2]) == pytest.approx(1.0, abs=1e-6)
        obs, _, terminated, truncated, info = env.step(int(rng.choice(3, p=[0.6, 0.2, 0.2])))
        blocked += int(not np.any(obs["last_action"]))
        if terminated or truncated:
            break
    assert step > 100 and blocked > 0  # a long walk, and one that hit walls (odometry zeros)
    with pytest.raises(ConfigError, match="start pose"):
        nav.reset()
        nav.act(obs)


def test_training_rollouts_give_the_heads_the_envs_pose(task_path):
    from distnav.train.rollout import EnvBatch

    models = robot_models()
    envs = [NavEnv(task_path, resolution=RES, start="random") for _ in range(3)]
    seen = []
    head = models.head("all")
    original = head.forward

    def forward(embedding, goal, hidden, last_action=None, pose=None):
        seen.append(pose.clone())
        return original(embedding, goal, hidden, last_action, pose)

    head.forward = forward
    batch = EnvBatch(envs, seed=0, model=models)
    start = batch.poses.copy()
    batch.collect(models, "all", 5, torch.Generator().manual_seed(0), lambda *a: None, aux=False)
    assert np.allclose(seen[0].numpy(), start)  # the first step acts from the reset poses
    assert np.allclose(batch.poses, [env._info()["pose"] for env in envs], atol=1e-6)


def test_an_any_goal_run_reads_its_goal_relative_to_the_robot_unless_told_otherwise(task_path):
    from distnav.config import load_task
    from distnav.train.trainer import model_for

    task = load_task(task_path)
    assert model_for(ModelConfig(), task, "any").goal_frame == "robot"
    assert model_for(ModelConfig(), task, "task").goal_frame == "global"  # the paper's route runs, as before
    assert model_for(ModelConfig(goal_frame="global"), task, "any").goal_frame == "global"
    assert model_for(ModelConfig(goal_frame="robot"), task, "task").goal_frame == "robot"
    # ... its position in polar form there (distance and bearing), the paper's x, y in the global frame
    assert model_for(ModelConfig(), task, "any").goal_format == "polar"
    assert model_for(ModelConfig(), task, "task").goal_format == "cartesian"
    assert model_for(ModelConfig(goal_format="cartesian"), task, "any").goal_format == "cartesian"
