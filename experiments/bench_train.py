"""Training benchmarks: frames/s of one Hogwild worker against a plain loop, 2 workers against 1, FLOPs.

Targets (issue #3, the 2-core CPU machine, one thread per worker): ≥ 1,200 frames/s per worker at
64² with the auxiliary decoder; Hogwild overhead (shared weights pulled, gradients pushed, shared
optimizer) ≤ 10 % of a plain single-process loop of the same model and loss; 2 workers ≥ 1.8 × 1.

Everything runs on the real environment (Task 1's start room, observation cache) and the real
worker code (distnav.train.worker). ``DISTNAV_BENCH_TASK`` picks another task,
``DISTNAV_BENCH_SECONDS`` the length of one measuring window (default 3 s; each figure is the best
of three windows, because the machine may be shared).
"""

from __future__ import annotations

import dataclasses
import multiprocessing as mp
import os
import time
from typing import cast

import torch

from distnav.config import Precision

TASK = os.environ.get("DISTNAV_BENCH_TASK", "1")
SECONDS = float(os.environ.get("DISTNAV_BENCH_SECONDS", "3"))
WINDOWS = 3
"""Each figure is the best of this many back-to-back windows of SECONDS (the machine is shared)."""
WARMUP_UPDATES = 2


def matmul_gflops(n: int = 1024, seconds: float = 2.0, dtype: torch.dtype = torch.float32) -> float:
    """This CPU's matrix-multiply throughput on one thread in ``dtype`` (fp32 or bf16), GFLOP/s."""
    torch.set_num_threads(1)
    a, b = torch.rand(n, n).to(dtype), torch.rand(n, n).to(dtype)
    a @ b
    count, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        a @ b
        count += 1
    return 2 * n**3 * count / (time.perf_counter() - start) / 1e9


def _setup(resolution: int, envs: int, aux: bool = True, precision: str = "fp32", task_name: str = TASK):
    from distnav.config import load_task
    from distnav.env import load_world
    from distnav.train_config import TrainConfig

    task = load_task(task_name, resolution=resolution)
    load_world(task).ensure_cache(progress=False)
    cfg = TrainConfig(task=task_name, envs_per_worker=envs, precision=cast(Precision, precision))
    cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, resolution=resolution, aux=aux))
    return task, cfg


def _timed(step, frames_per_call: int) -> float:
    """Frames/s of repeated ``step()`` calls: the best of WINDOWS windows of SECONDS, after a warm-up."""
    for _ in range(WARMUP_UPDATES):
        step()
    best = 0.0
    for _ in range(WINDOWS):
        calls, start = 0, time.perf_counter()
        while time.perf_counter() - start < SECONDS:
            step()
            calls += 1
        best = max(best, calls * frames_per_call / (time.perf_counter() - start))
    return best


def _plain_loop(resolution: int, envs: int, aux: bool, precision: str, out) -> None:
    out.put(_plain_loop_fps(resolution, envs, aux, precision))


def plain_loop_fps(resolution: int, envs: int, aux: bool = True, precision: str = "fp32") -> float:
    """The same model, rollout and loss with torch.optim.Adam and no sharing at all, in a fresh
    process like a worker's (so both start from the same state)."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    os.environ["OMP_NUM_THREADS"] = "1"
    p = ctx.Process(target=_plain_loop, args=(resolution, envs, aux, precision, out), daemon=True)
    p.start()
    fps = out.get(timeout=600)
    p.join(60)
    return fps


def _plain_loop_fps(resolution: int, envs: int, aux: bool = True, precision: str = "fp32") -> float:
    from distnav.model import RegionModels
    from distnav.precision import autocast, memory_format
    from distnav.train.rollout import EnvBatch
    from distnav.train.worker import WorkerSpec, make_envs, rollout_loss

    torch.set_num_threads(1)
    task, cfg = _setup(resolution, envs, aux, precision)
    region = task.region_names[0]
    spec = WorkerSpec(0, region, 0, region, task, cfg, time.time())
    # torch's stubs for Module.to omit its memory_format= form
    model = RegionModels(cfg.model, [region]).to(memory_format=memory_format(precision))  # type: ignore[call-overload]
    optimizer = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    batch = EnvBatch(make_envs(spec), spec.seed, model)
    sampler = torch.Generator().manual_seed(0)

    def step():
        with autocast(precision):  # as the worker does
            rollout = batch.collect(model, region, cfg.n_steps, sampler, lambda *a: None, aux)
            loss = rollout_loss(model, rollout, cfg)
        optimizer.zero_grad()
        loss.total.backward()
        torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.max_grad_norm)
        optimizer.step()

    fps = _timed(step, envs * cfg.n_steps)
    batch.close()
    return fps


def _worker_process(spec, shared, optimizer, counters, stop):
    from distnav.train.worker import train_worker

    torch.set_num_threads(1)
    train_worker(spec, shared, optimizer, counters, report=lambda message: None, should_stop=stop.is_set)


def hogwild_fps(resolution: int, envs: int, workers: int = 1, aux: bool = True, precision: str = "fp32",
                task_name: str = TASK, serve: int | None = None) -> float:
    """Total frames/s of ``workers`` spawned Hogwild worker processes (the trainer's own worker loop); worker k
    trains the task's region k (modulo the number of regions), or with ``serve`` the first ``serve`` regions
    are dealt to the workers, each training its own in turn (``distnav train --workers``)."""
    from distnav.model import RegionModels
    from distnav.train.shared_optim import make_optimizer
    from distnav.train.worker import SharedCounters, WorkerSpec, served_regions

    task, cfg = _setup(resolution, envs, aux, precision, task_name)
    regions = task.region_names
    shared = RegionModels(cfg.model, regions)
    shared.share_memory()
    optimizer = make_optimizer("adam", shared.parameters(), cfg.lr, cfg.optimizer_eps).share_memory()
    ctx = mp.get_context("spawn")
    counters = SharedCounters(ctx, len(regions), workers)
    stop = ctx.Event()
    os.environ["OMP_NUM_THREADS"] = "1"
    processes = []
    for rank in range(workers):
        region = regions[rank % len(regions)]
        serves = served_regions(rank, workers, serve) if serve else ()
        spec = WorkerSpec(rank, region, regions.index(region), region, task, cfg, time.time(), serves)
        p = ctx.Process(target=_worker_process, args=(spec, shared, optimizer, counters, stop), daemon=True)
        p.start()
        processes.append(p)

    def next_update(after: int) -> tuple[int, float]:
        """Wait for the update counter to pass ``after``; → (frames, time) at that moment."""
        while counters.updates.value <= after:
            time.sleep(0.001)
            if not all(p.is_alive() for p in processes):
                raise RuntimeError("a benchmark worker died")
        return counters.frames.value, time.perf_counter()

    best = 0.0
    frames0, start = next_update(WARMUP_UPDATES * workers)
    for _ in range(WINDOWS):
        time.sleep(SECONDS)
        frames1, end = next_update(counters.updates.value)  # both ends on an update: no partial rollouts
        best = max(best, (frames1 - frames0) / (end - start))
        frames0, start = frames1, end
    stop.set()
    for p in processes:
        p.join(60)
    return best


def flops_per_frame(resolution: int, aux: bool = True) -> dict[str, int]:
    from distnav.model import ModelConfig, RegionModels, count_flops

    return count_flops(RegionModels(ModelConfig(resolution=resolution, aux=aux), ["r"]))


def print_probe_ratios() -> None:
    """The ``--precision auto`` probe's bf16 ÷ fp32 speed at each size it decides (distnav.train.precision_probe):
    the timing tests/test_precision.py leaves to `make bench` (a timed test fails on a loaded machine)."""
    from distnav.train import precision_probe as probe
    from distnav.train_config import profile_config

    print(f"\n--precision auto's probe (best of {probe.PROBE_UPDATES} updates; bf16 chosen from "
          f"{probe.PROBE_MARGIN:.2f}×):")
    print("| resolution | B | n-steps | fp32 time ÷ bf16 time |\n|---|---|---|---|")
    for resolution, envs in ((32, 4), (64, 4), (64, 16), (256, 16)):
        cfg = profile_config(envs_per_worker=envs)
        ratio = probe.bf16_speedup(cfg, resolution)
        print(f"| {resolution}² | {envs} | {cfg.n_steps} | {ratio:.2f}× |", flush=True)


def main() -> None:
    peak = {"fp32": matmul_gflops(), "bf16": matmul_gflops(dtype=torch.bfloat16)}
    print(f"task {TASK}; one-thread 1024² matmul: fp32 {peak['fp32']:.0f} GFLOP/s, bf16 {peak['bf16']:.0f} GFLOP/s; "
          f"best of {WINDOWS} windows of {SECONDS:g} s")
    print("\n| resolution | B | plain loop fp32 / bf16 frames/s | Hogwild worker fp32 frames/s | bf16 frames/s "
          "| bf16 ÷ fp32 | forward MFLOP/frame | bf16 training GFLOP/s (≈3× fwd) | of the bf16 matmul peak |")
    print("|---|---|---|---|---|---|---|---|---|")
    for resolution in (64, 128, 256):
        flops = sum(flops_per_frame(resolution).values())
        for envs in (1, 4, 16):
            plain = {p: plain_loop_fps(resolution, envs, precision=p) for p in ("fp32", "bf16")}
            hog = {p: hogwild_fps(resolution, envs, precision=p) for p in ("fp32", "bf16")}
            achieved = 3 * flops * hog["bf16"] / 1e9
            print(f"| {resolution}² | {envs} | {plain['fp32']:,.0f} / {plain['bf16']:,.0f} | {hog['fp32']:,.0f} "
                  f"| {hog['bf16']:,.0f} | {hog['bf16'] / hog['fp32']:.2f}× | {flops / 1e6:.1f} | {achieved:.1f} "
                  f"| {100 * achieved / peak['bf16']:.1f}% |", flush=True)
    print_probe_ratios()
    noaux = hogwild_fps(64, 16, aux=False)
    print(f"\n64², B = 16, without the auxiliary decoder: {noaux:,.0f} frames/s per worker (fp32)")
    one = hogwild_fps(64, 16, workers=1)
    two = hogwild_fps(64, 16, workers=2)
    print(f"\nworkers at 64², B = 16: 1 → {one:,.0f} frames/s, 2 → {two:,.0f} frames/s, speed-up {two / one:.2f}×"
          f" on {os.cpu_count()} cores")


if __name__ == "__main__":
    main()
