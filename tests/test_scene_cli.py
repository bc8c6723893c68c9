"""`distnav scene build|show|info` end to end on a tiny task."""

import json

import h5py
import numpy as np
import pytest
from PIL import Image

from conftest import run
from distnav.world.world import World
from scenes import two_rooms, write_task


def test_build_show_info(tmp_path):
    task = write_task(tmp_path / "task", two_rooms(table=True), name="cli_build")  # its own cache folder
    out = tmp_path / "out"
    code, output = run("scene", "build", "--task", task, "--out", out, "--jobs", "2")
    assert code == 0, output
    assert {"grid.npz", "map.png"} <= {p.name for p in out.iterdir()}  # a user's mesh stays where it is
    assert Image.open(out / "map.png").size[0] > 400

    code, output = run("scene", "info", "--task", task, "--json")
    assert code == 0, output
    info = json.loads(output)
    assert info["cells_per_region"] == {"room_a": 28, "room_b": 36}
    assert info["route_actions"] == 12 and info["route_regions"] == ["room_a", "room_b"]
    assert len(info["cache"]) == 1
    regions = tmp_path / "one-region.yaml"  # a user's regions file, inspected before training with it
    regions.write_text("regions:\n  - {name: everywhere, box: [-50, -50, 50, 50]}\n")
    code, output = run("scene", "info", "--task", task, "--regions", regions, "--map", tmp_path / "one.png")
    assert code == 0, output
    assert "{'everywhere': 64}" in output and "route_regions: ['everywhere']" in output
    assert Image.open(tmp_path / "one.png").size[0] > 400

    cache = World.load(task).cache_path(info["cache"][0].split("-")[2])
    with h5py.File(cache) as f:
        assert f["observations"].shape == (256, 32, 32, 3) and f["observations"].dtype == np.uint8
        assert f["poses"].shape == (256, 3) and f["next_pose"].shape == (256, 3)
        assert set(np.unique(f["regions"][()])) == {0, 1}
        assert f.attrs["complete"] and f.attrs["build_processes"] == 2  # --jobs 2
        assert json.loads(f.attrs["agent"])["resolution"] == 32

    view = tmp_path / "view.png"
    code, output = run("scene", "show", "--task", task, "--pose", "0.6", "1.4", "0", "--out", view,
                       "--resolution", "64")
    assert code == 0, output
    image = np.asarray(Image.open(view))
    assert image.shape == (64, 64, 3) and image.std() > 5


def test_cache_is_reused_and_rebuilt_when_the_camera_changes(tmp_path):
    task = write_task(tmp_path, two_rooms())
    world = World.load(task)
    first = world.ensure_cache(jobs=1, progress=False)
    mtime = first.stat().st_mtime_ns
    assert world.ensure_cache(jobs=1, progress=False) == first and first.stat().st_mtime_ns == mtime
    wider = World.load(task, fov_deg=90)
    assert wider.cache_path(world.open_cache().attrs["backend"]) != first
    second = wider.ensure_cache(jobs=1, progress=False)
    assert second != first and first.exists()
    assert not np.array_equal(wider.open_cache().images[0], world.open_cache().images[0])


def test_a_killed_builds_leftovers_go_and_its_renderers_stop(tmp_path):
    """A build killed outright (SIGKILL, a closed terminal) cannot clean up: the next build of the same cache
    deletes its temporary file, and a renderer whose parent is gone stops instead of rendering on."""
    import multiprocessing as mp
    import os

    from distnav.world import cache as obs_cache

    task = write_task(tmp_path, two_rooms())
    world = World.load(task)
    from distnav.world.render import select_backend

    path = world.cache_path(select_backend("auto"))
    path.parent.mkdir(parents=True, exist_ok=True)
    dead = path.with_name(f".{path.name}.999999999.tmp")  # no such process
    mine = path.with_name(f".{path.name}.{os.getpid()}.tmp")  # a build still running (this process)
    for leftover in (dead, mine):
        leftover.write_bytes(b"half a cache")
    obs_cache._remove_stale_builds(path)
    assert not dead.exists() and mine.exists()
    mine.unlink()

    world.ensure_cache(jobs=1, progress=False)  # (its pixels are not the point: its backend is)
    job = obs_cache.RenderJob(mesh_path=str(world.source.path), transform=world.source.transform,
                              camera_height=world.task.agent.camera_height, fov_deg=world.task.agent.fov_deg,
                              resolution=world.task.agent.resolution, backend=world.open_cache().attrs["backend"],
                              floor_height=world.grid.floor_height, path=str(tmp_path / "scratch.bin"), offset=0,
                              num_poses=64, pose_indices=np.arange(64), poses_xyt=world.poses_xyt[:64])
    (tmp_path / "scratch.bin").write_bytes(bytes(64 * job.resolution ** 2 * 3))
    ctx = mp.get_context("spawn")
    counter, errors = ctx.Value("l", 0), ctx.Queue()
    # Its parent is this process; told another, it reads as orphaned after its first eight views.
    renderer = ctx.Process(target=obs_cache._worker_main, args=(job, counter, errors, 1, os.getpid() + 1))
    renderer.start()
    renderer.join(60)
    assert renderer.exitcode == 1 and counter.value == 8


def test_a_small_scene_renders_in_one_process_and_a_large_one_in_one_a_core(monkeypatch):
    from distnav.world import cache

    monkeypatch.setattr(cache.os, "cpu_count", lambda: 4)
    regions = np.repeat(np.arange(12), 100)  # 1,200 poses in 12 regions: two processes, not twelve
    assert [len(c) for c in cache.split_jobs(regions, None)] == [600, 600]
    assert len(cache.split_jobs(regions[:300], None)) == 1 and len(cache.split_jobs(np.zeros(50_000), None)) == 4
    chunks = cache.split_jobs(regions, 5)  # --jobs: balanced chunks covering every pose once
    assert len(chunks) == 5 and np.array_equal(np.concatenate(chunks), np.arange(1200))


def _aborting_renderer(job, counter, errors, gl_threads, parent=None, done=None):
    """Renderers of which the last aborts (as a GL library does: SIGABRT, no Python error) while the first is still
    rendering."""
    import os
    import time

    if job.pose_indices[0] != 0:
        time.sleep(0.5)
        os.abort()
    time.sleep(60)


def test_a_renderer_that_aborts_is_the_one_the_error_names(tmp_path, monkeypatch):
    """A renderer that aborts every time it is started fails the build after its restarts; the other renderers are
    stopped (SIGTERM) then, and the error names the one that failed first and how far the build got, not the signal
    that stopped the rest."""
    from distnav.errors import DistnavError
    from distnav.world import cache as obs_cache

    monkeypatch.setattr(obs_cache, "_worker_main", _aborting_renderer)
    template = dict(mesh_path="-", transform=np.eye(4), camera_height=1.0, fov_deg=90.0, resolution=8, backend="-",
                    floor_height=0.0)
    poses = np.zeros((4, 3))
    with pytest.raises(DistnavError, match=r"after 0 of 4 views: killed by SIGABRT"):
        obs_cache._render(tmp_path / "x.bin", 0, template, poses, np.zeros(4), 2, False, False)


def _renderer_that_aborts_once(job, counter, errors, gl_threads, parent=None, done=None):
    """The last chunk's renderer writes two views and aborts; started again, it records the views it was given."""
    import json
    import os
    from pathlib import Path

    marker = Path(job.path + ".aborted")
    if job.pose_indices[-1] == job.num_poses - 1 and not marker.exists():
        with counter.get_lock():
            counter.value += 2
        done.value += 2
        marker.touch()
        os.abort()
    if marker.exists() and job.pose_indices[-1] == job.num_poses - 1:
        Path(job.path + ".restarted").write_text(json.dumps([int(i) for i in job.pose_indices]))
    with counter.get_lock():
        counter.value += len(job.pose_indices)


def test_a_renderer_killed_by_a_signal_starts_again_where_it_stopped(tmp_path, monkeypatch):
    import json

    from distnav.world import cache as obs_cache

    monkeypatch.setattr(obs_cache, "_worker_main", _renderer_that_aborts_once)
    template = dict(mesh_path="-", transform=np.eye(4), camera_height=1.0, fov_deg=90.0, resolution=8, backend="-",
                    floor_height=0.0)
    assert obs_cache._render(tmp_path / "x.bin", 0, template, np.zeros((8, 3)), np.zeros(8), 2, False, False) == 2
    assert json.loads((tmp_path / "x.bin.restarted").read_text()) == [6, 7]  # chunk 4–7, two written before the abort
