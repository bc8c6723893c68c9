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
import sys
from pathlib import Path

from experiments import common, reproduce
from experiments.common import RESOLUTION, exit_status, run_stages
from experiments.matrix import RESULTS, RunSpec
from experiments.report import write_precision_report

ROOT = Path("runs/precision")
OUT = RESULTS / "precision"
STAGES = tuple(stage for stage in common.STAGES if stage != "curve")
PAPER_RESOLUTION = 256
"""The paper's image size, at which the study trains one bf16 run."""


def study(budget_low: str, budget_paper: str) -> list[tuple[RunSpec, str, int]]:
    """(run, budget, resolution) of every run of the study: fp32 and bf16 at RESOLUTION (2 seeds each), bf16 at
    PAPER_RESOLUTION."""
    runs = [(RunSpec("1", "shaped", "regional", seed, ROOT, f"{precision}-{RESOLUTION}", ("--precision", precision)),
             budget_low, RESOLUTION) for seed in (1, 2) for precision in ("fp32", "bf16")]
    runs.append((RunSpec("1", "shaped", "regional", 1, ROOT, f"bf16-{PAPER_RESOLUTION}", ("--precision", "bf16")),
                 budget_paper, PAPER_RESOLUTION))
    return runs


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.precision", description=__doc__.split("\n\n")[0])
    p.add_argument("--budget-64", default="8m", help=f"wall-clock budget of each {RESOLUTION}² run (default 8m)")
    p.add_argument("--budget-256", default="30m", help=f"wall-clock budget of the {PAPER_RESOLUTION}² run (default 30m)")
    p.add_argument("--only", choices=[str(RESOLUTION), str(PAPER_RESOLUTION)], help="only the runs at this resolution")
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES)
    args = p.parse_args(argv)
    runs = [r for r in study(args.budget_64, args.budget_256) if args.only is None or str(r[2]) == args.only]

    def train_all() -> None:
        for spec, budget, resolution in runs:
            reproduce.train(spec, budget, resolution)

    def build_all() -> None:
        for spec, _, _ in runs:
            reproduce.build_db(spec)

    status = exit_status("precision", lambda: run_stages(args.stages, {
        "train": train_all,
        "db": build_all,
        "evaluate": lambda: reproduce.evaluate("1", ROOT, args.trials, OUT, ["task"])}))
    if status:
        return status
    if "report" in args.stages:
        print(f"wrote {write_precision_report(RESULTS)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
