"""The denser views of continuous motion (distnav.world.views, ``views="dense"``): a view near every pose a
robot can stand at, within the stated bounds; the lattice's own views among them; a drifted heading seen."""

from __future__ import annotations

import math

import numpy as np
import pytest

from distnav.errors import ConfigError
from distnav.world.motion import Motion
from distnav.world.views import ViewGrid
from scenes import two_rooms


@pytest.fixture(scope="module")
def task_path(tmp_path_factory, cache_dir):
    from scenes import write_task

    return write_task(tmp_path_factory.mktemp("views"), two_rooms(table=True), agent={"resolution": 16})


@pytest.fixture(scope="module")
def world(task_path):
    from distnav.env import load_world

    return load_world(str(task_path))


def test_every_pose_of_long_noisy_walks_has_a_view_within_the_bounds(world):
    views = ViewGrid.of(world.grid)
    metres, degrees = views.error_bounds()
    assert metres == pytest.approx(0.2 * math.sqrt(2) / 2) and degrees == 180 / views.headings
    poses = views.poses_xyt()
    motion, rng = Motion(world.grid, world.task.agent.step, world.task.agent.turn_deg, "robot", 2.0), \
        np.random.default_rng(0)
    pose = tuple(float(v) for v in world.poses_xyt[world.start_pose])
    for _ in range(3000):
        pose = motion.move(pose, int(rng.choice(3, p=[0.6, 0.2, 0.2])), rng).pose
        view = views.view(*pose)
        assert view >= 0
        x, y, theta = poses[view]
        assert math.hypot(x - pose[0], y - pose[1]) <= metres + 1e-9
        off = math.degrees(abs((theta - pose[2] + math.pi) % (2 * math.pi) - math.pi))
        assert off <= degrees + 1e-6


def test_the_lattices_poses_are_among_the_views_and_look_the_same(world):
    from distnav.env import NavEnv

    env = NavEnv(world.task, world=world, motion="continuous", views="dense")
    lattice = world.open_cache()
    for pose in range(0, world.num_poses, 7):
        obs, info = env.reset(options={"pose": tuple(world.poses_xyt[pose])})
        assert info["pose_index"] == pose and np.array_equal(obs["image"], lattice.images[pose])
    env.close()


def test_a_heading_that_drifted_is_seen_with_dense_views_and_not_without(world):
    from distnav.env import NavEnv

    x, y, theta = world.poses_xyt[world.start_pose]
    drifted = (float(x), float(y), float(theta) + math.radians(22.5))
    seen = {}
    for views in ("lattice", "dense"):
        env = NavEnv(world.task, world=world, motion="continuous", views=views)
        straight, _ = env.reset(options={"pose": (float(x), float(y), float(theta))})
        turned, info = env.reset(options={"pose": drifted})
        assert info["pose_index"] == world.start_pose  # the bookkeeping stays the lattice pose's
        seen[views] = not np.array_equal(straight["image"], turned["image"])
        env.close()
    assert seen == {"lattice": False, "dense": True}


def test_dense_views_need_continuous_motion(task_path):
    from conftest import assert_error
    from distnav.env import NavEnv

    with pytest.raises(ConfigError, match="views"):
        NavEnv(task_path, views="dense")
    with pytest.raises(ConfigError, match="views"):
        NavEnv(task_path, motion="continuous", views="fine")
    assert_error(["train", "--task", task_path, "--views", "dense", "--max-frames", "10", "--out",
                  str(task_path.parent / "never")], "views", "needs motion 'continuous'")
    assert not (task_path.parent / "never").exists()


def test_a_run_trains_and_is_evaluated_with_dense_views(task_path, tmp_path):
    import json

    from conftest import TINY_TRAIN, run
    from distnav.runs import read_run_config
    from distnav.train_config import train_options

    out = tmp_path / "dense"
    code, output = run("train", "--task", task_path, "--out", out, "--regions", "none", "--motion", "continuous",
                       "--actuation-noise", "gaussian", "--views", "dense", "--handoff-episodes", "0", *TINY_TRAIN)
    assert code == 0, output
    cfg, _, _ = read_run_config(out)
    assert cfg.views == "dense" and "--views dense" in train_options(cfg)
    code, output = run("build-db", "--run", out, "--dense-views")  # the denser views embedded: re-localisation's
    assert code == 0, output
    from distnav.nav.navigator import Navigator

    nav = Navigator.from_run(out, relocalise=True)
    assert len(nav.relocaliser.poses) == nav.run.world.view_grid.num_views
    code, output = run("evaluate", "--task", task_path, "--run", out, "--trials", "2", "--max-steps", "20",
                       "--motion", "continuous", "--views", "dense", "--relocalise", "--no-references",
                       "--json", tmp_path / "e.json")
    assert code == 0, output
    settings = json.loads((tmp_path / "e.json").read_text())["settings"]
    assert settings["views"] == "dense" and settings["relocalise"]


def test_scene_build_renders_the_dense_views_and_says_their_bounds(task_path, world):
    from conftest import run

    code, output = run("scene", "build", "--task", task_path, "--dense-views", "--jobs", "2")
    assert code == 0, output
    views = world.view_grid
    assert f"dense views: {views.num_views:,} ({len(views.points):,} positions × 16 headings; a view ≤ 0.14 m " \
           "and 11.25° off)" in output
    cache = world.open_views()
    assert len(cache) == views.num_views and np.allclose(cache.poses, views.poses_xyt(), atol=1e-5)
