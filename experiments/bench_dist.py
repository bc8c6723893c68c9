"""Several machines (issue #14): what one synchronisation of a multi-rank run costs, and a projection.

Two processes on this machine synchronise the parameters of a run's model (distnav.train.distributed.
model_sync, gloo on loopback) as the ranks of `torchrun ... -m distnav_cli train` do every
``--sync-interval`` seconds: bytes per rank, milliseconds per synchronisation (best of a few rounds),
and the fraction of the interval it takes. The workers keep training during it (only each rank's
trainer process takes part), so that fraction bounds what it costs in frames/s.

Projection to N machines of this size on a 10 Gb/s network: a ring all-reduce moves
2 (N − 1) / N × the bytes per rank, plus 2 (N − 1) latencies of 50 µs; frames/s ≈ N × one machine's
frames/s × (1 − that time / the interval). One machine's frames/s is measured here (Task 3, three
single-thread workers at 64², B = 16), so the projection assumes the regions divide evenly.
"""

from __future__ import annotations

import datetime
import os
import socket
import time

import torch
import torch.multiprocessing as mp

ROUNDS = 10
NETWORK_BYTES_S = 10e9 / 8
LATENCY_S = 50e-6


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _rank(rank: int, world: int, port: int, heads: int, out) -> None:
    import torch.distributed as dist

    from distnav.model import ModelConfig, RegionModels
    from distnav.train.distributed import model_sync

    torch.set_num_threads(1)
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port))
    dist.init_process_group("gloo", rank=rank, world_size=world, timeout=datetime.timedelta(seconds=60))
    names = [f"r{k}" for k in range(heads)]
    models = RegionModels(ModelConfig(resolution=64), names)
    params = model_sync(models, set(names[rank::world]))  # rank r trains heads r, r + N, … (deal_workers)
    params.synchronise()  # warm-up
    best = float("inf")
    for _ in range(ROUNDS):
        dist.barrier()
        start = time.perf_counter()
        params.synchronise()
        best = min(best, time.perf_counter() - start)
    if rank == 0:
        out.put((params.bytes, best))
    dist.destroy_process_group()


def sync_cost(heads: int, world: int = 2) -> tuple[int, float]:
    """(bytes per rank, seconds per synchronisation) of a model with ``heads`` heads over ``world`` local ranks."""
    ctx = mp.get_context("spawn")
    out = ctx.Queue()
    port = _free_port()
    procs = [ctx.Process(target=_rank, args=(r, world, port, heads, out)) for r in range(world)]
    for p in procs:
        p.start()
    result = out.get(timeout=300)
    for p in procs:
        p.join(60)
    return result


def main() -> None:
    from distnav.train_config import TrainConfig
    from experiments.bench_train import hogwild_fps

    interval = TrainConfig().sync_interval
    print(f"| model | bytes per rank | ms per synchronisation (2 ranks, gloo, loopback) | of the {interval:g} s interval |")
    print("|---|---|---|---|")
    costs = {}
    for label, heads in (("Task 1 (3 heads)", 3), ("Task 3 (12 heads)", 12)):
        size, seconds = sync_cost(heads)
        costs[heads] = size
        print(f"| {label} | {size / 2**20:.1f} MiB | {1000 * seconds:.0f} | {100 * seconds / interval:.2f}% |", flush=True)
    one = hogwild_fps(64, 16, workers=3, precision="bf16", task_name="3")
    print(f"\nProjection, Task 3, one machine {one:,.0f} frames/s (3 workers, 64², B = 16, bf16), 10 Gb/s, "
          f"ring all-reduce every {interval:g} s:")
    print("\n| machines | all-reduce time | of the interval | projected frames/s |")
    print("|---|---|---|---|")
    for n in (2, 8, 32):
        seconds = 2 * (n - 1) / n * costs[12] / NETWORK_BYTES_S + 2 * (n - 1) * LATENCY_S
        print(f"| {n} | {1000 * seconds:.0f} ms | {100 * seconds / interval:.2f}% | "
              f"{n * one * (1 - seconds / interval):,.0f} |")


if __name__ == "__main__":
    main()
