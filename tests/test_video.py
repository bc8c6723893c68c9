"""Episode videos (distnav.nav.video): what a trial records for them, the frames drawn, MP4 read back, the GIF
fallback, the choice of episodes, and `distnav evaluate --video-dir` / `distnav navigate --video` on a tiny run."""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from conftest import assert_error, run
from distnav.config import load_task
from distnav.nav import video
from distnav.nav.policies import ConstantPolicy, OraclePolicy
from distnav.nav.trials import make_trial_envs, run_trials
from distnav.world.world import World

MAX_STEPS = 30
needs_mp4 = pytest.mark.skipif(not video.mp4_available(), reason="MP4 needs the video extra: pip install -e '.[video]'")


@pytest.fixture(scope="module")
def task(distinct_anygoal):
    return distinct_anygoal[0]


@pytest.fixture(scope="module")
def scene(task):
    """(world, trial envs, two oracle trials)."""
    world = World.load(load_task(task))
    envs = make_trial_envs(world, 2, MAX_STEPS)
    return world, envs, run_trials(OraclePolicy(envs), envs, 2, progress=False)


def read_mp4(path: Path) -> tuple[tuple[int, int], list[np.ndarray]]:
    """(width, height) and the (H, W, 3) uint8 frames of an MP4, decoded by imageio-ffmpeg."""
    import imageio_ffmpeg

    reader = imageio_ffmpeg.read_frames(str(path))
    meta = next(reader)
    w, h = meta["size"]
    return (w, h), [np.frombuffer(f, np.uint8).reshape(h, w, 3) for f in reader]


class PlanScript:
    """A policy with a selector and a plan: forward every step, voting region 1 and door 0 on even steps, region 0
    and no door (−1) on odd ones (what evaluation must copy into each trial)."""

    has_selector = True
    region_names = ("room_a", "room_b")

    def reset(self, batch, seed=None, start=None):
        self.step = 0
        self.selected = np.zeros(batch, np.int64)
        self.plan_doors = np.zeros(batch, np.int64)

    def act_batch(self, images, goals, rows, last_actions=None):
        self.selected[rows] = 1 - self.step % 2
        self.plan_doors[rows] = -(self.step % 2)
        self.step += 1
        return np.zeros(len(rows), np.int64)


# -------------------------------------------------------------------------------------------- what a trial records
def test_a_trial_records_the_actions_it_took_and_replaying_them_walks_its_poses(scene):
    world, envs, trials = scene
    trial = trials[0]
    assert trial.success and len(trial.taken) == trial.actions and trial.taken.dtype == np.int64
    assert trial.doors is None  # the oracle has no plan
    env = envs[0]
    _, info = env.reset(seed=0)
    poses = [info["pose_index"]]
    for action in trial.taken:
        poses.append(env.step(int(action))[4]["pose_index"])
    assert poses == trial.poses.tolist()


def test_a_trial_records_the_plans_next_door_each_step(scene):
    world, envs, _ = scene
    trial = run_trials(PlanScript(), envs, 1, progress=False)[0]
    steps = np.arange(trial.actions)
    assert trial.doors.tolist() == (-(steps % 2)).tolist()
    assert trial.selected.tolist() == (1 - steps % 2).tolist()  # world indices: room_a 0, room_b 1
    assert run_trials(ConstantPolicy(0), envs, 1, progress=False)[0].doors is None


def test_a_navigator_without_a_planner_has_no_plan_doors():
    import torch

    from distnav.model import ModelConfig, RegionModels
    from distnav.nav.navigator import Navigator

    torch.manual_seed(0)
    nav = Navigator(RegionModels(ModelConfig(resolution=16, hidden_dim=16, embedding_dim=16), ["whole"]))
    assert nav.plan_doors is None


# -------------------------------------------------------------------------------------------- the frames
def test_each_frame_shows_the_camera_the_robot_in_its_voted_colour_and_the_plans_door(scene):
    world, envs, _ = scene
    images = world.open_cache().images
    trial = run_trials(PlanScript(), envs, 1, progress=False)[0]
    canvas = video.EpisodeCanvas(world)
    frames = list(video.episode_frames(trial, world, images, title="scripted", canvas=canvas))
    assert len(frames) == trial.actions + 1 and [f.step for f in frames] == list(range(trial.actions + 1))
    assert frames[-1].seconds == video.HOLD_SECONDS and frames[0].seconds == pytest.approx(1 / video.FPS)
    width, height = canvas.size
    assert width % 2 == 0 and height % 2 == 0
    mh = canvas.background.shape[0]
    map_top = canvas.header + (height - canvas.header - mh) // 2
    view_top = canvas.header + (height - canvas.header - canvas.view_size) // 2
    door = np.rint(canvas.to_pixels(np.asarray(world.graph.doors[0].centre))[0]).astype(int)
    orange = np.array(video._rgb(video.DOOR_COLOUR))
    for k, frame in enumerate(frames):
        assert frame.image.shape == (height, width, 3) and frame.image.dtype == np.uint8
        # The camera panel is the cached image of the pose, upscaled by whole pixels.
        view = frame.image[view_top:view_top + canvas.view_size, :canvas.view_size]
        s = canvas.view_scale
        assert np.array_equal(view[::s, ::s], images[trial.poses[k]])
        # The robot is drawn in the colour of the region that voted (room_b green on even steps, room_a blue).
        px, py = np.rint(canvas.to_pixels(world.poses_xyt[trial.poses[k]][None, :2])[0]).astype(int)
        robot = frame.image[map_top + py, canvas.view_size + px]
        region = trial.selected[min(k, trial.actions - 1)]
        assert np.array_equal(robot, video._rgb(video.region_colour(region)))
        # The plan's door: a marker at its centre on the steps that head for it, nothing where the plan is −1
        # (unless the robot stands on it).
        if np.hypot(*(door - (px, py))) < 12:
            continue
        at_door = frame.image[map_top + door[1], canvas.view_size + door[0]]
        shows_door = k < trial.actions and trial.doors[k] == 0
        assert np.array_equal(at_door, orange) == shows_door, k


# -------------------------------------------------------------------------------------------- the writers
@needs_mp4
def test_an_episode_becomes_an_mp4_that_reads_back_frame_for_frame(scene, tmp_path):
    world, _, trials = scene
    trial = trials[0]
    written = video.write_episode(tmp_path / "walk.mp4", trial, world, title="oracle",
                                  goal=video.world_goal(world))
    assert written == tmp_path / "walk.mp4" and not list(tmp_path.glob(".walk*"))  # no temporary file left
    size, frames = read_mp4(written)
    canvas = video.EpisodeCanvas(world)
    assert size == canvas.size
    hold = int(round(video.HOLD_SECONDS * video.FPS))
    assert len(frames) == trial.actions + hold  # one frame a step, the last held
    first = next(video.episode_frames(trial, world, world.open_cache().images, title="oracle", canvas=canvas))
    assert np.abs(frames[0].astype(int) - first.image.astype(int)).mean() < 6  # lossy H.264, same picture


def test_without_imageio_ffmpeg_the_video_is_a_gif(scene, tmp_path, monkeypatch):
    world, _, trials = scene
    trial = trials[1]
    monkeypatch.setitem(sys.modules, "imageio_ffmpeg", None)  # `import imageio_ffmpeg` now raises ImportError
    assert not video.mp4_available()
    written = video.write_episode(tmp_path / "walk.mp4", trial, world)
    assert written == tmp_path / "walk.gif" and not (tmp_path / "walk.mp4").exists()
    gif = Image.open(written)
    assert gif.format == "GIF" and gif.n_frames == trial.actions + 1
    assert gif.size == video.EpisodeCanvas(world).size
    gif.seek(gif.n_frames - 1)
    assert gif.info["duration"] == 1000 * video.HOLD_SECONDS


@needs_mp4
def test_a_gif_name_is_a_gif_even_with_imageio_ffmpeg(scene, tmp_path):
    world, _, trials = scene
    written = video.write_episode(tmp_path / "walk.gif", trials[0], world)
    assert written == tmp_path / "walk.gif" and Image.open(written).format == "GIF"


@needs_mp4
def test_the_failures_come_first_on_request_and_name_their_files(scene, tmp_path):
    world, envs, trials = scene
    stuck = run_trials(ConstantPolicy(1), envs, 2, progress=False)  # turning on the spot never arrives
    mixed = [trials[0], stuck[0], trials[1], stuck[1]]
    assert [t.success for t in mixed] == [True, False, True, False]
    assert video.choose_episodes(mixed, 3) == [0, 1, 2]
    assert video.choose_episodes(mixed, 3, failures_first=True) == [1, 3, 0]
    assert video.choose_episodes(mixed, 10, failures_first=True) == [1, 3, 0, 2]
    written = video.write_episodes(tmp_path / "videos", mixed, world, [1, 3, 0], name="mixed")
    assert [p.name for p in written] == ["episode-0001-failure.mp4", "episode-0003-failure.mp4",
                                         "episode-0000-success.mp4"]
    assert all(p.is_file() for p in written)


# -------------------------------------------------------------------------------------------- the CLI
@pytest.fixture(scope="module")
def anygoal_run(distinct_anygoal):
    """A tiny --goals any run of the two rooms (a few hundred frames), with its kNN selector."""
    return distinct_anygoal[1]


def test_an_any_goal_navigator_records_its_plans_doors(task, anygoal_run, scene):
    from distnav.nav.navigator import Navigator

    world, envs, _ = scene
    trials = run_trials(Navigator.from_run(anygoal_run, seed=1), envs, 2, progress=False)
    for trial in trials:
        assert trial.doors is not None and len(trial.doors) == trial.actions
        assert set(trial.doors.tolist()) <= {-1, 0}  # the one door, or none in the goal's room
        # Heading for the door exactly where the voted region is not the goal's (room_b).
        assert ((trial.doors == 0) == (trial.selected != world.region_names.index("room_b"))).all()


@needs_mp4
def test_evaluate_writes_the_chosen_episodes_of_each_run(task, anygoal_run, tmp_path):
    out = tmp_path / "videos"
    code, output = run("evaluate", "--task", task, "--run", anygoal_run, "--trials", "3", "--max-steps", "15",
                       "--no-references", "--video-dir", out, "--videos", "2", "--failures-first")
    assert code == 0, output
    files = sorted((out / "regional-noaux").iterdir())  # a sub-folder per run, named by its method
    assert len(files) == 2 and all(f.suffix == ".mp4" for f in files), files
    assert f"wrote 2 episode videos under {out}" in output
    size, frames = read_mp4(files[0])
    assert size[0] % 2 == 0 and size[1] % 2 == 0 and len(frames) >= 2
    assert_error(["evaluate", "--task", task, "--run", anygoal_run, "--videos", "2"], "--video-dir")


@needs_mp4
def test_navigate_writes_its_walk(anygoal_run, tmp_path):
    code, output = run("navigate", "--run", anygoal_run, "--from", "room_a", "--to", "room_b", "--max-steps", "12",
                       "--video", tmp_path / "walk.mp4")
    assert code == 0, output
    assert f"wrote {tmp_path / 'walk.mp4'}" in output
    steps = int(output.split("success: " if "success: " in output else "failure: ")[1].split(" actions")[0])
    _, frames = read_mp4(tmp_path / "walk.mp4")
    assert len(frames) == steps + int(round(video.HOLD_SECONDS * video.FPS))


def test_under_noise_a_frame_shows_the_believed_pose_beside_the_true_one(task):
    """Continuous motion with the robot model: the trial records the true and the believed poses, the path is drawn
    from the true one, and the believed pose adds its hollow circle (the frame differs where it is drawn)."""
    import dataclasses

    world = World.load(load_task(task))
    envs = make_trial_envs(world, 1, 60, motion={"motion": "continuous", "actuation_noise": "robot",
                                                 "noise_multiplier": 2.0})
    trial = run_trials(OraclePolicy(envs), envs, 1, progress=False)[0]
    assert trial.path_xyt.shape == trial.believed_xyt.shape == (trial.actions + 1, 3)
    assert np.array_equal(trial.path_xyt[0], trial.believed_xyt[0])  # the start is known
    apart = np.hypot(*(trial.path_xyt[:, :2] - trial.believed_xyt[:, :2]).T)
    assert apart[-1] > 0.01, apart  # the odometry drifted
    canvas = video.EpisodeCanvas(world)
    images = world.open_cache().images
    shown = list(video.episode_frames(trial, world, images, canvas=canvas))[-1].image
    plain = list(video.episode_frames(dataclasses.replace(trial, believed_xyt=None), world, images,
                                      canvas=canvas))[-1].image
    assert (shown != plain).any()
