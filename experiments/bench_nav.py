"""Navigation benchmarks: build-db throughput, selector latency per call, navigator steps/s in evaluate.

Measured on Task 1 (``DISTNAV_BENCH_TASK``) at the CPU profile's 64² (``DISTNAV_BENCH_RES``) with a
randomly initialised model of the paper's sizes: speed does not depend on the weights. One thread.
The selector must keep up with every step: its latency per call is compared with one navigator step.
"""

from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path
from typing import Any

TASK = os.environ.get("DISTNAV_BENCH_TASK", "1")
RESOLUTION = int(os.environ.get("DISTNAV_BENCH_RES", "64"))


def _models(world):
    import torch

    from distnav.model import ModelConfig, RegionModels

    torch.manual_seed(0)
    return RegionModels(ModelConfig(resolution=world.task.agent.resolution), world.region_names).eval()


def build_db_throughput(world, models, extra: int = 256) -> dict[str, Any]:
    """Embeddings/s over the cached poses, and over live off-grid renders (render + embed); the database built."""
    from distnav.nav.database import build_database, model_embed_fn

    embed = model_embed_fn(models)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        db = build_database(world, embed, Path(tmp) / "a.h5", progress=False)
        cached = len(db) / (time.perf_counter() - start)
        start = time.perf_counter()
        db = build_database(world, embed, Path(tmp) / "b.h5", extra=extra, progress=False)
        with_extra = time.perf_counter() - start
    extra_rate = extra / max(with_extra - world.num_poses / cached, 1e-9) if extra else 0.0
    return {"cached embeddings/s": cached, "off-grid render+embed/s": extra_rate, "database": db}


def selector_latency(selector, dim: int, calls: int = 200, batch: int = 1, image: int = 64) -> float:
    """Mean seconds of one ``predict`` call on a batch of ``batch`` random embeddings (and ``image``² random
    views, for a selector that reads images)."""
    import numpy as np
    import torch

    x = torch.rand(batch, dim)
    views = np.random.default_rng(0).integers(0, 256, (batch, image, image, 3), dtype=np.uint8)
    selector.predict(x, views)
    start = time.perf_counter()
    for _ in range(calls):
        selector.predict(x, views)
    return (time.perf_counter() - start) / calls


def selector_latencies(db, region_names) -> dict[str, float]:
    """Seconds per predict() of one embedding, for kNN over this database, kNN over 40,000 entries
    (a paper-sized scene at 256², with off-grid views), and the MLP."""
    import numpy as np

    from distnav.nav.selector import KNNSelector, MLPSelector

    labels = np.arange(len(db)) % len(region_names)
    out = {}
    knn = KNNSelector(region_names).fit(db, labels)
    out[f"knn, {len(db)} entries"] = selector_latency(knn, db.shape[1])
    big = np.random.default_rng(0).random((40_000, db.shape[1]), dtype=np.float32)
    knn_big = KNNSelector(region_names).fit(big, np.arange(len(big)) % len(region_names))
    out["knn, 40,000 entries"] = selector_latency(knn_big, db.shape[1])
    mlp = MLPSelector(region_names, epochs=1).fit(db, labels)
    out["mlp"] = selector_latency(mlp, db.shape[1])
    out["knn, 40,000 entries, batch 100"] = selector_latency(knn_big, db.shape[1], calls=50, batch=100)
    for resolution in (64, 256):  # the fine-tuned CNN reads the image: its own encoder pass per view
        from distnav.model import ModelConfig
        from distnav.nav.selector import CNNSelector

        cnn = CNNSelector(region_names, ModelConfig(resolution=resolution))
        cnn.net = cnn._build().eval()
        out[f"cnn, {resolution}² image"] = selector_latency(cnn, db.shape[1], image=resolution)
    return out


def navigator_steps_per_second(world, models, selector, batch: int, trials: int, max_steps: int) -> float:
    """Navigator steps/s inside the evaluation loop (env steps included), ``batch`` trials in lockstep."""
    from distnav.nav.navigator import Navigator
    from distnav.nav.trials import make_trial_envs, run_trials

    nav = Navigator(models, selector)
    envs = make_trial_envs(world, batch, max_steps)
    start = time.perf_counter()
    results = run_trials(nav, envs, trials, progress=False)
    return sum(r.actions for r in results) / (time.perf_counter() - start)


def main() -> None:
    import torch

    from distnav.nav.selector import KNNSelector
    from distnav.world.world import World

    torch.set_num_threads(1)
    world = World.load(TASK, resolution=RESOLUTION)
    world.ensure_cache(progress=True)
    models = _models(world)
    print(f"task {world.task.name}, {world.num_poses} poses at {RESOLUTION}², one thread")

    rates = build_db_throughput(world, models)
    print("\nbuild-db")
    print(f"  cached poses:       {rates['cached embeddings/s']:10,.0f} embeddings/s")
    print(f"  off-grid views:     {rates['off-grid render+embed/s']:10,.0f} renders+embeddings/s")

    print("\nselector, one embedding per call")
    db = rates["database"]
    for name, seconds in selector_latencies(db.embeddings, world.region_names).items():
        print(f"  {name:32s} {1e3 * seconds:8.3f} ms")

    selector = KNNSelector(world.region_names).fit(db.embeddings, db.regions)
    print("\nfp32 against bf16 (RegionModels.use_precision; the run's training precision by default)")
    for precision in ("fp32", "bf16"):
        models.use_precision(precision)
        embed = build_db_throughput(world, models, extra=0)["cached embeddings/s"]
        nav = navigator_steps_per_second(world, models, selector, 100, 100, 100)
        print(f"  {precision}: build-db {embed:10,.0f} embeddings/s; navigator, 100 trials in lockstep {nav:10,.0f} steps/s")
    models.use_precision("fp32")
    print("\nnavigator in evaluate (encoder + selector + head + env step), fp32")
    for batch, trials, steps in ((1, 2, 300), (100, 100, 100)):
        sps = navigator_steps_per_second(world, models, selector, batch, trials, steps)
        per_step = 1e3 / sps * batch
        print(f"  {batch:3d} trial(s) in lockstep: {sps:10,.0f} steps/s  ({per_step:6.2f} ms per batched step)")
    one = navigator_steps_per_second(world, models, selector, 1, 1, 200)
    full = 100 * 1000 / navigator_steps_per_second(world, models, selector, 100, 100, 50)
    print(f"\n  a Table II row (100 trials × 1000 steps, all failing) at batch 100: ~{full:,.0f} s; one robot: "
          f"{one:,.0f} steps/s = {1e3 / one:.2f} ms per action")


if __name__ == "__main__":
    main()
