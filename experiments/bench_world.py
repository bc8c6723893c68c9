"""World benchmarks: render FPS per backend and resolution, cached env steps/s, cache build time.

Targets (issue #2, one core of the 2-core CPU machine): cached ``step()`` ≥ 50,000/s at 256²;
live render ≥ 150 FPS at 256² (OSMesa); cache build on 2 processes ≥ 1.6× one process.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time

TASK = os.environ.get("DISTNAV_BENCH_TASK", "1")


def render_fps(backend: str, resolution: int, frames: int = 300) -> float:
    """Live render FPS of the task's scene, in a fresh process (the GL platform is per process)."""
    code = f"""
import json, time, numpy as np
from distnav.world.render import select_backend
select_backend({backend!r})
from distnav.world.world import World
w = World.load({TASK!r}, resolution={resolution})
poses = w.poses_xyt[np.random.default_rng(0).integers(0, w.num_poses, {frames})]
with w.renderer({backend!r}) as r:
    w.render_pose(r, *poses[0])
    t = time.perf_counter()
    for x, y, th in poses:
        w.render_pose(r, x, y, th)
    print(json.dumps({{"fps": {frames} / (time.perf_counter() - t)}}))
"""
    env = {**os.environ, "PYOPENGL_PLATFORM": backend, "OMP_NUM_THREADS": "1"}
    env.pop("DISTNAV_BACKEND_OK", None)
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    if proc.returncode != 0:
        return float("nan")
    return json.loads(proc.stdout.strip().splitlines()[-1])["fps"]


def cached_steps_per_second(resolution: int, steps: int = 50_000) -> float:
    import numpy as np

    from distnav.env import NavEnv

    env = NavEnv(TASK, resolution=resolution, start="random", max_episode_steps=10**9)
    env.world.ensure_cache(progress=False)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 3, steps)
    t = time.perf_counter()
    for a in actions:
        _, _, terminated, truncated, _ = env.step(a)
        if terminated or truncated:
            env.reset()
    return steps / (time.perf_counter() - t)


def cache_build(resolution: int, jobs: int, task: str = TASK) -> tuple[float, int, int]:
    """(seconds, views, bytes on disk) of building ``task``'s observation cache from nothing."""
    from distnav.world.world import World

    saved = os.environ.get("DISTNAV_CACHE")
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["DISTNAV_CACHE"] = tmp  # a fresh cache: nothing reused
        try:
            world = World.load(task, resolution=resolution)
            t = time.perf_counter()
            path = world.ensure_cache(jobs=jobs, progress=False)
            return time.perf_counter() - t, world.num_poses, os.path.getsize(path)
        finally:
            if saved is None:
                os.environ.pop("DISTNAV_CACHE")
            else:
                os.environ["DISTNAV_CACHE"] = saved


def cache_build_seconds(resolution: int, jobs: int) -> float:
    return cache_build(resolution, jobs)[0]


def main() -> None:
    from distnav.world.world import World

    world = World.load(TASK)
    print(f"task {world.task.name}: {world.grid.num_cells} cells, {world.num_poses} poses")
    print("\n| backend | resolution | live render FPS (1 process) |")
    print("|---|---|---|")
    for backend in ("osmesa", "egl"):
        for res in (64, 256):
            print(f"| {backend} | {res}² | {render_fps(backend, res):.0f} |", flush=True)
    print("\n| resolution | cached env step()/s (1 process) |")
    print("|---|---|")
    for res in (64, 256):
        print(f"| {res}² | {cached_steps_per_second(res):,.0f} |", flush=True)
    res = 256
    one = cache_build_seconds(res, 1)
    two = cache_build_seconds(res, 2)
    print(f"\ncache build at {res}² ({world.num_poses} views): 1 process {one:.1f} s, 2 processes {two:.1f} s, "
          f"speed-up {one / two:.2f}×")


if __name__ == "__main__":
    main()
