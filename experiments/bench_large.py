"""The large building (issue #12): Task 3's observation cache, and many single-thread workers on few cores.

- Cache build of Task 3 (12 regions, ~10k poses) at 64² and 256² on 2 rendering processes: seconds,
  views/s, and the size of the cache (memory-mapped by every worker, so also what it adds to memory).
- Total frames/s of 3, 6 and 12 single-thread Hogwild workers (one per region, as `distnav train --task 3` runs
  them) against 3 on this machine, at 64², B = 16, bf16 where `auto` would pick it. Target: within 10 %.
  And the 12 regions dealt to 3 workers, each training its four in turn (`distnav train --task 3 --workers 3`).
"""

from __future__ import annotations

import argparse
import os
import sys

TASK = "3"


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(prog="python -m experiments.bench_large", description=__doc__.split("\n\n")[0])
    p.add_argument("--parts", nargs="+", choices=("cache", "workers"), default=["cache", "workers"])
    parts = p.parse_args(argv or []).parts  # `make bench` calls main() with none
    if "cache" in parts:
        cache_rows()
    if "workers" in parts:
        worker_rows()


def cache_rows() -> None:
    from experiments.bench_world import cache_build

    print("| Task 3 cache | views | build (2 processes) | views/s | size |")
    print("|---|---|---|---|---|")
    for resolution in (64, 256):
        seconds, views, size = cache_build(resolution, 2, TASK)
        print(f"| {resolution}² | {views:,} | {seconds:.0f} s | {views / seconds:,.0f} | {size / 2**20:,.0f} MiB |",
              flush=True)


def worker_rows() -> None:
    from distnav.precision import cpu_has_bf16_engines
    from experiments.bench_train import hogwild_fps

    precision = "bf16" if cpu_has_bf16_engines() else "fp32"
    fps = {w: hogwild_fps(64, 16, workers=w, precision=precision, task_name=TASK) for w in (3, 6, 12)}
    served = hogwild_fps(64, 16, workers=3, precision=precision, task_name=TASK, serve=12)
    print(f"\nTask 3 at 64², B = 16, {precision}, single-thread workers on {os.cpu_count()} cores: "
          f"3 → {fps[3]:,.0f} frames/s, 6 → {fps[6]:,.0f} frames/s, 12 → {fps[12]:,.0f} frames/s ({fps[12] / fps[3]:.2f}×); "
          f"the 12 regions on 3 workers (--workers 3) → {served:,.0f} frames/s ({served / fps[3]:.2f}×)")


if __name__ == "__main__":
    main(sys.argv[1:])
