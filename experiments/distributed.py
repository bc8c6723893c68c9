"""Learning parity of a run on two ranks (issue #14): Task 1, shaped profile, regional method, at equal total
frames, one rank (3 workers, one machine as always) against two ranks on this machine (`torchrun --standalone
--nproc-per-node 2`: rank 0 trains two regions, rank 1 one, 3 workers in all, parameters synchronised every
10 s), with each way of combining the ranks' changes (``--sync-mode sum``, the default, and ``average``),
two seeds each; then each run's selector and 100 trials from the task's start.
Writes experiments/results/distributed/task1.json, and REPORT.md from it (experiments/report/distributed.py:
load, decide, render). Every stage skips what is done.

    python -m experiments.distributed                    # ≈ 40 min on 2 cores at the default 800k frames
    python -m experiments.distributed --stages report    # rewrite the report from the JSON
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from experiments import common
from experiments.commands import run_command
from experiments.common import RESOLUTION, exit_status, run_stages
from experiments.matrix import RESULTS, RunSpec
from experiments.report.distributed import TASK, write_distributed_report
from experiments.reproduce import build_db, distnav, evaluate, train_to_budget

VARIANTS = {"1rank": (1, "–"), "2ranks-sum": (2, "sum"), "2ranks": (2, "average")}
"""Run folder suffix → (ranks, sync mode). The averaging runs keep the folder name they were first made with."""
STAGES = tuple(stage for stage in common.STAGES if stage != "curve")
FOLDER = RESULTS / "distributed"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m experiments.distributed", description=__doc__.split("\n\n")[0])
    p.add_argument("--frames", type=int, default=800_000, help="frames of every run, all ranks together")
    p.add_argument("--seeds", type=int, default=2)
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--runs", type=Path, default=Path("runs/distributed"))
    p.add_argument("--results", type=Path, default=FOLDER)
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES)
    p.add_argument("--variants", nargs="+", default=list(VARIANTS), choices=list(VARIANTS),
                   help="which runs to train and build selectors for (all are evaluated and reported)")
    return p.parse_args(argv)


def launcher(ranks: int) -> Callable[..., None]:
    """How the study runs `distnav ARGS` for a run on ``ranks`` ranks: as a user types it (one), or under
    `torchrun --standalone --nproc-per-node RANKS` on this machine."""
    if ranks == 1:
        return distnav

    def under_torchrun(*args: str) -> None:
        command = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc-per-node", str(ranks),
                   "-m", "distnav_cli", *args]
        print("\n$ " + " ".join(command), flush=True)
        run_command(command)

    return under_torchrun


def train(spec: RunSpec, ranks: int, mode: str, frames: int) -> None:
    """Bring one run to its ``frames`` with the engine's rule (keep, resume or train: reproduce.train_to_budget),
    on ``ranks`` ranks combining their changes by ``mode``."""
    args = spec.train_args(str(frames), RESOLUTION) + ([] if ranks == 1 else ["--sync-mode", mode])
    train_to_budget(spec.path, str(frames), args, launch=launcher(ranks))


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    specs = [(RunSpec(TASK, "shaped", "regional", seed, args.runs, variant=variant), *VARIANTS[variant])
             for variant in args.variants for seed in range(1, args.seeds + 1)]

    def train_all() -> None:
        for spec, ranks, mode in specs:
            train(spec, ranks, mode, args.frames)

    def build_all() -> None:
        for spec, *_ in specs:
            build_db(spec)

    status = exit_status("distributed", lambda: run_stages(args.stages, {
        "train": train_all,
        "db": build_all,
        "evaluate": lambda: evaluate(TASK, args.runs, args.trials, args.results, ["task"])}))
    if status:
        return status
    if "report" in args.stages:
        print(f"wrote {write_distributed_report(args.results, VARIANTS)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
