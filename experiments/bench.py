"""`make bench`: every benchmark of the project, one after another, printed as tables.

Speed lives here, never in timed tests. Each part is a module with a ``main()``.
"""

from __future__ import annotations

import importlib
import sys

PARTS = ["experiments.bench_world", "experiments.bench_train", "experiments.bench_update", "experiments.bench_motion", "experiments.bench_nav", "experiments.bench_anygoal", "experiments.bench_runtime",
         "experiments.bench_large", "experiments.bench_dist"]


def main(argv: list[str] | None = None) -> int:
    from distnav.allocator import keep_freed_memory

    keep_freed_memory()  # as every worker and the distnav command (bench_update measures without it too)
    wanted = argv if argv else PARTS
    for name in wanted:
        module = importlib.import_module(name if "." in name else f"experiments.{name}")
        print(f"\n=== {module.__name__} ===", flush=True)
        module.main()
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
