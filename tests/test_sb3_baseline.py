"""experiments.sb3_baseline and the wrapper it feeds SB3 through: the robot-frame goal as a head reads it, a
training that resumes to its budget, and an evaluated row in the any-goal study's JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from distnav.env import NavEnv
from distnav.model import polar_features, robot_frame
from distnav.wrappers import RobotFrameGoal, polar_goal
from scenes import two_rooms, write_task


def test_the_polar_goal_is_the_heads_own_input():
    rng = np.random.default_rng(0)
    goals, poses = rng.uniform(-5, 5, (20, 3)), rng.uniform(-5, 5, (20, 3))
    ours = np.stack([polar_goal(g, p, 10.0) for g, p in zip(goals, poses)])
    heads = polar_features(robot_frame(torch.tensor(goals), torch.tensor(poses)), 10.0).numpy()
    assert np.allclose(ours, heads, atol=1e-5)
    # straight ahead, 3 m: ρ/s = 0.3, bearing (1, 0); the goal turned 90° left of the robot's heading
    assert np.allclose(polar_goal((3, 0, np.pi / 2), (0, 0, 0), 10.0), [0.3, 1, 0, 0, 1], atol=1e-6)


def test_the_wrapper_reads_the_believed_pose_and_leaves_the_rest(tmp_path):
    env = RobotFrameGoal(NavEnv(write_task(tmp_path, two_rooms(), agent={"resolution": 64}), goal="random",
                                max_episode_steps=20))
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    assert np.allclose(obs["goal"], polar_goal(env.unwrapped._goal, info["pose_estimate"], env.goal_scale))
    obs, _, _, _, info = env.step(0)
    assert obs["image"].shape == (64, 64, 3) and env.observation_space.contains(obs)


def test_a_run_trains_to_its_budget_resumes_and_is_evaluated_into_the_studys_json(tmp_path, monkeypatch):
    pytest.importorskip("stable_baselines3")
    import experiments.sb3_baseline as sb3
    from experiments import anygoal
    from experiments.report import anygoal as report

    task = write_task(tmp_path, two_rooms(), agent={"resolution": 64})
    monkeypatch.setattr(anygoal, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(sb3, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(sb3, "episodes_file", lambda t: tmp_path / "runs" / "episodes.json.gz")
    monkeypatch.setattr(sb3, "EPISODES", {str(task): 6})
    monkeypatch.setattr(sb3, "SAVE_EVERY", 256)
    from distnav.nav.settings import EvaluationSettings

    study = sb3.evaluation_settings
    monkeypatch.setattr(sb3, "evaluation_settings",  # the route's 100 trials of 1000 actions: 4 of 50 here
                        lambda t, kind, greedy: study(t, kind, greedy) if kind == "episodes"
                        else EvaluationSettings(trials=4, max_steps=50))
    monkeypatch.setattr(report, "RESULTS", tmp_path / "results")
    (tmp_path / "results").mkdir()
    common = ["--tasks", str(task), "--envs", "2", "--threads", "1"]
    monkeypatch.setattr(sb3, "BUDGETS", {str(task): 512})
    assert sb3.main([*common, "--stages", "train"]) == 0
    out = sb3.run_dir(str(task), 1)
    assert json.loads((out / "state.json").read_text())["frames"] == 512
    assert sb3.main([*common, "--budget", "1024", "--stages", "train"]) == 0  # resumed, not begun again
    assert json.loads((out / "state.json").read_text())["frames"] == 1024
    config = json.loads((out / "config.json").read_text())
    assert config["seed"] == 1 and config["hyperparameters"] == sb3.HYPERPARAMETERS
    assert sb3.main([*common, "--stages", "evaluate"]) == 0
    episodes = json.loads((tmp_path / "results" / f"task{task}-episodes.json").read_text())
    row = episodes["runs"][str(out)]
    assert row["trials"] == 6 and row["frames"] == 1024 and row["budget"]["trained_frames"] == 1024
    assert "Stable-Baselines3" in row["train_options"][0]
    route = json.loads((tmp_path / "results" / f"task{task}-route.json").read_text())
    assert route["runs"][str(out)]["trials"] == 4
