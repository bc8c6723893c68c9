"""The deployed navigator's speed: per-step latency (encoder, selector, head) of the training stack's navigator
and of the robot-side runtime on its exported bundle (with and without re-localisation against Task 1's database of
one view a pose), at 64² and 256², one core, batch 1; at 64², Task 3's any-goal runtime without and with
re-localising over its denser views (distnav.world.views, with DENSE_SETTINGS: the largest database a built-in
task has, and the largest kNN selector); the bundle's load
time, the runtime process's peak memory, and the bundles' sizes for Task 1 and Task 3.

Random weights of the paper's sizes (speed does not depend on them) and a kNN selector over as many embeddings
as the task has poses (the size of its database). Writes experiments/results/runtime_bench.json and the table
experiments/results/runtime_bench.md, which docs/robot.md's "Latency" quotes (tests/test_readme_runtime.py keeps
them equal). ``DISTNAV_BENCH_STEPS`` sets the steps timed per resolution.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

RESULTS = Path(__file__).parent / "results"
JSON = RESULTS / "runtime_bench.json"
TABLE = RESULTS / "runtime_bench.md"
STEPS = int(os.environ.get("DISTNAV_BENCH_STEPS", "400"))
WARMUP = 30
RESOLUTIONS = (64, 256)
RELOCALISING = "runtime, re-localising"
"""The runtime correcting its dead-reckoned pose every step from the bundle's database (distnav_runtime.relocalise)."""
DENSE_TASK = "3"
"""The task whose denser views make the dense database's row (the largest built-in floor)."""


def _navigator_parts(task: str, resolution: int, folder: Path, any_goal: bool = False, dense: bool = False):
    """(world, models, selector, bundle folder): random models over the task's regions, a kNN selector over one
    random embedding per pose, exported with a database of random embeddings over the lattice's poses, or over
    the denser views' (``dense``)."""
    import torch

    from distnav.config import ModelConfig
    from distnav.env import load_world
    from distnav.export import write_bundle
    from distnav.model import RegionModels
    from distnav.nav.selector import KNNSelector
    from distnav.world.views import ViewGrid

    world = load_world(task, resolution)
    torch.manual_seed(0)
    models = RegionModels(ModelConfig(resolution=resolution, goal_frame="robot" if any_goal else "global",
                                     goal_format="polar" if any_goal else "cartesian"),
                          list(world.region_names)).eval()
    rng = np.random.default_rng(0)
    bank = rng.random((world.num_poses, 256), dtype=np.float32)
    selector = KNNSelector(list(world.region_names)).fit(bank, rng.integers(len(world.region_names), size=world.num_poses))
    views = ViewGrid.of(world.grid).poses_xyt() if dense else world.poses_xyt
    database = (rng.random((len(views), 256), dtype=np.float32) if dense else bank, views)
    out = folder / f"task{task}-{resolution}{'-any' if any_goal else ''}{'-dense' if dense else ''}"
    write_bundle(out, models, selector, world, graph=world.graph if any_goal else None, force=True,
                 database=database)  # re-localisation's database: one view a pose, or the denser views
    return world, models, selector, out


def _percentiles(samples: list[float]) -> dict[str, float]:
    ms = np.asarray(samples) * 1e3
    return {"p50_ms": round(float(np.percentile(ms, 50)), 3), "p99_ms": round(float(np.percentile(ms, 99)), 3)}


def _timed(frames, encoder, selector, head, step) -> dict:
    """p50/p99 of each part (``encoder(batch) -> embedding``, ``selector(embedding, batch)``, ``head(embedding)``)
    and of the whole ``step(frame)``, over ``frames`` after the first WARMUP."""
    parts: dict[str, list[float]] = {"encoder": [], "selector": [], "head": [], "step": []}
    for i, frame in enumerate(frames):
        batch = frame[None]
        t0 = time.perf_counter()
        embedding = encoder(batch)
        t1 = time.perf_counter()
        selector(embedding, batch)
        t2 = time.perf_counter()
        head(embedding)
        t3 = time.perf_counter()
        step(frame)
        t4 = time.perf_counter()
        if i >= WARMUP:
            for part, seconds in zip(parts, (t1 - t0, t2 - t1, t3 - t2, t4 - t3)):
                parts[part].append(seconds)
    return {part: _percentiles(s) for part, s in parts.items()}


def time_training_stack(world, models, selector, frames) -> dict:
    """The training stack's Navigator: each part, then the whole step."""
    import torch

    from distnav.nav.navigator import Navigator

    nav = Navigator(models, selector, sample=False)
    nav.reset()
    goal, hidden, still = world.goal_xyt, models.initial_hidden(1), np.zeros((1, 3), np.float32)
    with torch.no_grad():
        return _timed(frames, models.embed, selector.predict,
                      lambda e: models.act(world.region_names[0], e, goal[None], hidden, still),
                      lambda frame: nav.act(frame, goal, (0.0, 0.0, 0.0)))


def time_runtime(folder: Path, frames, relocalise: bool = False) -> dict:
    """The runtime's Navigator on the bundle: each part, then the whole step (``relocalise``: correcting its pose
    from the bundle's database every step, the robot standing at the task's start among its views)."""
    from distnav_runtime import Navigator

    robot = Navigator.load(folder, threads=1, relocalise=relocalise)
    robot.reset(start=robot.bundle.manifest.task.start)
    bundle = robot.bundle
    hd = int(bundle.manifest.model.hidden_dim)
    inputs = {"goal": np.zeros((1, 3), np.float32), "last_action": np.zeros((1, 3), np.float32),
              "pose": np.zeros((1, 3), np.float32), "h": np.zeros((1, hd), np.float32), "c": np.zeros((1, hd), np.float32)}
    return _timed(frames, bundle.embed, bundle.select, lambda e: bundle.act(0, {**inputs, "embedding": e}),
                  lambda frame: robot.act(frame, (0.0, 0.0, 0.0)))


LOAD = """
import sys, time, json
t = time.perf_counter()
from distnav_runtime import Navigator
import numpy as np
nav = Navigator.load(sys.argv[1], threads=1)
loaded = time.perf_counter() - t
r = nav.bundle.resolution
nav.reset(start=nav.bundle.manifest.task.start)
for _ in range(50):
    nav.act(np.zeros((r, r, 3), np.uint8))
# VmHWM, the peak resident size of this process's memory map (ru_maxrss would count the forking parent's peak)
peak = next(int(line.split()[1]) for line in open("/proc/self/status") if line.startswith("VmHWM"))
print(json.dumps({"load_s": loaded, "peak_mib": peak / 1024}))
"""


def load_and_memory(folder: Path) -> dict:
    """A fresh process: import the runtime, load the bundle (its hashes checked), 50 steps; its peak RSS."""
    env = {**os.environ, "OMP_NUM_THREADS": "1"}
    done = subprocess.run([sys.executable, "-c", LOAD, str(folder)], capture_output=True, text=True, env=env,
                          check=True)
    out = json.loads(done.stdout.strip().splitlines()[-1])
    return {"load_s": round(out["load_s"], 3), "peak_mib": round(out["peak_mib"], 1)}


def bundle_size(folder: Path) -> int:
    return sum(p.stat().st_size for p in folder.iterdir())


def _timing_row(resolution: int, navigator: str, t: dict) -> str:
    """One line of the latency table: each part's p50 / p99 and the whole step's rate."""
    cells = [f"{t[p]['p50_ms']:.2f} / {t[p]['p99_ms']:.2f}" for p in ("encoder", "selector", "head", "step")]
    return f"| {resolution}² | {navigator} | {' | '.join(cells)} | {1e3 / t['step']['p50_ms']:.0f} |"


def render(record: dict) -> str:
    lines = [f"One core of {record['machine']}, batch 1, {record['steps']} steps timed, p50 / p99 in ms "
             "(random weights of the paper's sizes, a kNN selector over one embedding per pose; "
             "`python -m experiments.bench_runtime`).", "",
             "| resolution | navigator | encoder | selector | head | whole step | steps/s (p50) |",
             "|---|---|---|---|---|---|---|"]
    for res in record["resolutions"]:
        for stack in ("training stack", "runtime", RELOCALISING):
            if stack not in res:  # a record from before the re-localising row
                continue
            lines.append(_timing_row(res["resolution"], stack, res[stack]))
    if "dense" in record:  # a record from before the dense database's rows has none
        d = record["dense"]
        for stack, label in (("runtime", f"runtime, Task {d['task']} any goal ({d['poses']:,} poses in the kNN)"),
                             (RELOCALISING, f"{RELOCALISING} over its {d['views']:,} denser views "
                                            f"(`{d['settings']}`)")):
            lines.append(_timing_row(d["resolution"], label, d[stack]))
    lines += ["", "| bundle | files | size on disk | load (fresh process) | peak memory (runtime process) |",
              "|---|---|---|---|---|"]
    for b in record["bundles"]:
        lines.append(f"| {b['name']} | {b['files']} | {b['size_bytes'] / 1e6:.1f} MB | {b['load_s']:.2f} s | "
                     f"{b['peak_mib']:.0f} MiB |")
    return "\n".join(lines) + "\n"


def main() -> None:
    import torch

    from distnav.io import atomic_write
    from distnav.runs import this_machine
    from distnav_runtime.manifest import DATABASE_FILE
    from distnav_runtime.relocalise import DENSE_SETTINGS, settings_for

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    record: dict[str, Any] = {"machine": this_machine()["cpu"], "steps": STEPS, "resolutions": [], "bundles": []}
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        for resolution in RESOLUTIONS:
            world, models, selector, bundle = _navigator_parts("1", resolution, folder)
            frames = rng.integers(0, 256, (STEPS + WARMUP, resolution, resolution, 3), dtype=np.uint8)
            entry: dict[str, Any] = {"resolution": resolution,
                                     "training stack": time_training_stack(world, models, selector, frames),
                                     "runtime": time_runtime(bundle, frames),
                                     RELOCALISING: time_runtime(bundle, frames, relocalise=True)}
            entry["speedup"] = round(entry["training stack"]["step"]["p50_ms"] / entry["runtime"]["step"]["p50_ms"], 2)
            record["resolutions"].append(entry)
            print(f"{resolution}²: training stack {entry['training stack']['step']}, runtime {entry['runtime']['step']}",
                  flush=True)
        dense_world, *_, bundle = _navigator_parts(DENSE_TASK, 64, folder, any_goal=True, dense=True)
        frames = rng.integers(0, 256, (STEPS + WARMUP, 64, 64, 3), dtype=np.uint8)
        with np.load(bundle / DATABASE_FILE) as db:
            poses = db["poses"]
        views = len(poses)
        settings = "DENSE_SETTINGS" if settings_for(poses) == DENSE_SETTINGS else "RelocaliseSettings()"
        record["dense"] = {"task": DENSE_TASK, "resolution": 64, "views": views, "settings": settings,
                           "poses": int(dense_world.num_poses), "runtime": time_runtime(bundle, frames),
                           RELOCALISING: time_runtime(bundle, frames, relocalise=True)}
        print(f"64², Task {DENSE_TASK}'s denser views ({views:,}): {record['dense'][RELOCALISING]['step']}", flush=True)
        for task, any_goal in (("1", False), ("3", True)):
            *_, bundle = _navigator_parts(task, 64, folder, any_goal)
            record["bundles"].append({"name": f"Task {task} at 64²{', any goal' if any_goal else ''}",
                                      "files": len(list(bundle.iterdir())), "size_bytes": bundle_size(bundle),
                                      **load_and_memory(bundle)})
    text = render(record)
    atomic_write(JSON, lambda p: p.write_text(json.dumps(record, indent=1) + "\n"))
    atomic_write(TABLE, lambda p: p.write_text(text))
    print(text)


if __name__ == "__main__":
    main()
