"""`make scaling`: how the cost of training grows with the building (issue #12's scaling study).

Routes of increasing length in the *same* building, Task 3: the goal reached from where its route
enters its k-th region from the goal (`distnav train --route-regions k`), for k = 2, 4 and 6 (all
the route's regions). For each k, profile (shaped, and sparse: the shaped profile without the
progress reward) and method (regional: the k route regions, one worker each; A3C: as many workers,
playing in the same k regions), a run of ``--minutes-per-region`` × k minutes that keeps a
checkpoint every minute; then each run's selector, 100 trials from the shortened route's start
(Table II), and every checkpoint from that start (20 trials), whose first minute at ≥ 80 % success
is the run's time to 80 %. ``experiments/results/scaling/REPORT.md`` holds the table and the
figure (success and time to 80 % against k, one line per method and profile) and the exponent of a
power-law fit of the time to 80 % against k (experiments/report/scaling.py: load, fit and claim, render).
Every stage skips what is done; runs resume.

    python -m experiments.scaling                          # everything (≈ 2 h 15 min on 2 cores at 2 min/region)
    python -m experiments.scaling --ks 2 --profiles shaped # one point of the series
    python -m experiments.scaling --stages report          # rewrite the report from the JSON
    python -m experiments.scaling --ks 4 --profiles sparse --methods regional \
        --train-extra "--rebalance 0.9" --variant rebalance  # beside the series: runs/…/sparse-rebalance
"""

from __future__ import annotations

import argparse
import shlex
import sys
import time
from pathlib import Path

from distnav.nav import SMOOTH_K
from experiments.common import RESOLUTION, STAGES, exit_status, run_stages
from experiments.matrix import PROFILE_ORDER, RESULTS, RunSpec
from experiments.report.scaling import CHECKPOINT_EVERY, TASK, write_report
from experiments.reproduce import TASK3_METHODS, build_db, curve, evaluate, train

KS = (2, 4, 6)
DEFAULT_PROFILES = ("shaped", "sparse")
"""The profiles the series trains unless --profiles says otherwise: with the progress reward and without it."""
FOLDER = RESULTS / "scaling"


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m experiments.scaling", description=__doc__.split("\n\n")[0])
    p.add_argument("--ks", nargs="+", type=int, default=list(KS), help="route lengths, in regions (default 2 4 6)")
    p.add_argument("--profiles", nargs="+", default=list(DEFAULT_PROFILES), choices=PROFILE_ORDER)
    p.add_argument("--methods", nargs="+", default=list(TASK3_METHODS), choices=TASK3_METHODS)
    p.add_argument("--minutes-per-region", type=float, default=2.0,
                   help="training budget per route region (default 2: k = 6 trains 12 minutes)")
    p.add_argument("--resolution", type=int, default=RESOLUTION)
    p.add_argument("--trials", type=int, default=100)
    p.add_argument("--curve-trials", type=int, default=20)
    p.add_argument("--runs", type=Path, default=Path("runs/scaling"))
    p.add_argument("--results", type=Path, default=FOLDER)
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES)
    p.add_argument("--train-extra", default="",
                   help="more `distnav train` options for a variant's runs, e.g. '--rebalance 0.9' (needs a --variant)")
    p.add_argument("--variant", default="",
                   help="a label for runs beside the series: their folders (and the report's profile) are <profile>-<variant>")
    args = p.parse_args(argv)
    if args.train_extra and not args.variant:
        p.error("--train-extra needs a --variant name (the runs' folders must differ from the series')")
    return args


def spec(k: int, profile: str, method: str, root: Path, variant: str = "", extra: tuple[str, ...] = ()) -> RunSpec:
    """The run of route length ``k``: runs/scaling/k<k>/task3/<profile>[-<variant>]/<method>-s1."""
    return RunSpec(TASK, profile, method, 1, root / f"k{k}", variant=variant, extra=("--route-regions", str(k), *extra))


def budget(k: int, minutes_per_region: float) -> str:
    return f"{int(round(minutes_per_region * k * 60))}s"


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    started = time.perf_counter()
    extra = tuple(shlex.split(args.train_extra))

    def every_k() -> None:
        for k in args.ks:
            specs = [spec(k, p, m, args.runs, args.variant, extra) for p in args.profiles for m in args.methods]
            root, results = args.runs / f"k{k}", args.results / f"k{k}"

            def train_all() -> None:
                for s in specs:
                    train(s, budget(k, args.minutes_per_region), args.resolution, checkpoint_every=CHECKPOINT_EVERY)

            def build_all() -> None:
                for s in specs:
                    build_db(s)

            run_stages(args.stages, {
                "train": train_all,
                "db": build_all,
                "evaluate": lambda: evaluate(TASK, root, args.trials, results, ["task"], SMOOTH_K),
                "curve": lambda: curve(TASK, root, args.curve_trials, results, SMOOTH_K)})

    status = exit_status("scaling", every_k)
    if status:
        return status
    if "report" in args.stages:
        print(f"wrote {write_report(args.results)}")
    print(f"\nscaling finished in {(time.perf_counter() - started) / 60:.1f} min", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
