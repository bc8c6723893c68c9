"""The bf16 study (issue 15): Task 1, shaped profile, the regional method in fp32 and bf16 at equal wall
clock (2 seeds, 64²), and in bf16 at the paper's 256²; evaluated like Table II and written to
experiments/results/precision/task1.json and, from it, experiments/results/precision/REPORT.md.

Every stage skips what is done and resumes what was interrupted (the reproduce script's own stages):

    python -m experiments.precision                      # all: about 32 + 30 minutes of training here
    python -m experiments.precision --only 64            # the fp32/bf16 pairs at 64²
    python -m experiments.precision --stages evaluate report
"""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path

from experiments import reproduce
from experiments.matrix import RESULTS, RunSpec
from experiments.report import write_precision_report

ROOT = Path("runs/precision")
OUT = RESULTS / "precision"
STAGES = ("train", "db", "evaluate", "report")


def study(budget_64: str, budget_256: str) -> list[tuple[RunSpec, str, int]]:
    """(run, budget, resolution) of every run of the study."""
    runs = [(RunSpec("1", "shaped", "regional", seed, ROOT, f"{precision}-64", ("--precision", precision)),
             budget_64, 64) for seed in (1, 2) for precision in ("fp32", "bf16")]
    runs.append((RunSpec("1", "shaped", "regional", 1, ROOT, "bf16-256", ("--precision", "bf16")), budget_256, 256))
    return runs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.precision", description=__doc__.split("\n\n")[0])
    p.add_argument("--budget-64", default="8m", help="wall-clock budget of each 64² run (default 8m)")
    p.add_argument("--budget-256", default="30m", help="wall-clock budget of the 256² run (default 30m)")
    p.add_argument("--only", choices=["64", "256"], help="only the runs at this resolution")
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES)
    args = p.parse_args(argv)
    runs = [r for r in study(args.budget_64, args.budget_256) if args.only is None or str(r[2]) == args.only]
    try:
        for spec, budget, resolution in runs:
            if "train" in args.stages:
                reproduce.train(spec, budget, resolution)
            if "db" in args.stages and (spec.path / "checkpoint.pt").is_file():
                reproduce.build_db(spec)
        if "evaluate" in args.stages:
            reproduce.evaluate("1", ROOT, args.trials, OUT, ["task"])
    except subprocess.CalledProcessError as err:
        print(f"precision: a step failed with exit status {err.returncode}", file=sys.stderr)
        return err.returncode
    if "report" in args.stages:
        print(f"wrote {write_precision_report(RESULTS)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
