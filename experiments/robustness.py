"""The robustness study (issue 43): route policies trained on the lattice and trained under noise, evaluated under
continuous motion with actuation and odometry noise (distnav.world.motion), regional against A3C.

The study is a spec and the reproduce engine: the runs are the reproduce matrix's (``runs/reproduce``: the lattice
rows of REPORT.md, and the ``<profile>-gaussian`` variant trained with ``--motion continuous --actuation-noise
gaussian``), each condition one ``distnav evaluate --motion continuous --actuation-noise MODEL --noise-multiplier X``
over every run of a task, merged into ``experiments/results/robustness/task<N>-<model>-<x>.json`` and kept while the
checkpoint, the selector and the settings are the same (:func:`experiments.reproduce.runs_to_evaluate`); the report
(experiments/report/robustness.py) is generated from those files.

    python -m experiments.robustness                          # evaluate what is trained, then the report
    python -m experiments.robustness --stages report
    python -m experiments.robustness --stages train           # train the noise runs first (1.6-1.7M frames each)

A run trained under noise is a reproduce variant; the train stage runs (and resumes) them:

    python -m experiments.reproduce --tasks 2 --profiles sparse --methods regional --task2-seeds 3 --first-seed 2 \\
        --budget 1700000 --variant gaussian --train-extra "--motion continuous --actuation-noise gaussian" \\
        --stages train db
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from distnav.nav import SMOOTH_K
from distnav.nav.settings import EvaluationSettings
from experiments import reproduce
from experiments.common import exit_status, run_stages
from experiments.matrix import RESULTS, RunSpec

ROOT = Path("runs/reproduce")
OUT = RESULTS / "robustness"
STAGES = ("train", "evaluate", "report")
NOISE_VARIANT = "gaussian"
"""The reproduce variant of the runs trained under noise: the gaussian model at multiplier 1."""
NOISE_TRAINING = ("--motion", "continuous", "--actuation-noise", "gaussian")


@dataclass(frozen=True)
class Condition:
    """One evaluation condition: a noise model at a multiplier, under continuous motion."""

    model: str
    multiplier: float

    @property
    def name(self) -> str:
        return f"{self.model}-{self.multiplier:g}"

    def settings(self, trials: int, smooth_k: int = SMOOTH_K) -> EvaluationSettings:
        return EvaluationSettings(trials=trials, smooth_k=smooth_k, starts="task", motion="continuous",
                                  actuation_noise=self.model, noise_multiplier=self.multiplier)

    def options(self) -> list[str]:
        return ["--motion", "continuous", "--actuation-noise", self.model, "--noise-multiplier", f"{self.multiplier:g}"]


CONDITIONS = (Condition("gaussian", 0.0), Condition("gaussian", 0.5), Condition("gaussian", 1.0),
              Condition("gaussian", 2.0), Condition("robot", 0.5), Condition("robot", 1.0))
"""Every condition the regional runs are evaluated under: multiplier 0 is continuous motion without noise (the
lattice's poses: its rows must equal the lattice evaluation's), 1 the model's own figures."""
BASELINE_CONDITIONS = (Condition("gaussian", 1.0), Condition("robot", 1.0))
"""The A3C baselines' conditions (a trial that fails takes all of its 1,000 steps: the costly rows)."""
TARGET = Condition("gaussian", 1.0)
"""Where issue 43's target is read: trained with noise, evaluated at the gaussian model's multiplier 1."""
SEEDS = {"1": (3,), "2": (2, 3)}
"""The seeds of each task's sparse rows trained on this machine (their lattice twins are REPORT.md's)."""
BUDGETS = {"1": "1600000", "2": "1700000"}
"""Each task's frame budget: the lattice rows' own, so a noise run gets the frames its lattice twin had."""


def study(task: str) -> list[tuple[RunSpec, tuple[Condition, ...]]]:
    """(run, its conditions) of a task: the lattice regional and A3C runs and the regional runs trained under noise."""
    runs: list[tuple[RunSpec, tuple[Condition, ...]]] = []
    for seed in SEEDS[task]:
        runs.append((RunSpec(task, "sparse", "regional", seed, ROOT), CONDITIONS))
        runs.append((RunSpec(task, "sparse", "a3c", seed, ROOT), BASELINE_CONDITIONS))
        runs.append((RunSpec(task, "sparse", "regional", seed, ROOT, NOISE_VARIANT, NOISE_TRAINING), CONDITIONS))
    return runs


def condition_json(results: Path, task: str, condition: Condition) -> Path:
    return Path(results) / f"task{task}-{condition.name}.json"


def evaluate(task: str, trials: int, results: Path) -> None:
    """Each condition's evaluation of the task's trained runs that have not been evaluated under it with this
    checkpoint and selector (the reproduce engine's rule), merged into its JSON."""
    results.mkdir(parents=True, exist_ok=True)
    trained = [(spec, conditions) for spec, conditions in study(task) if reproduce.RunDir(spec.path).is_trained()]
    for condition in CONDITIONS:
        runs = [spec.path for spec, conditions in trained if condition in conditions]
        out = condition_json(results, task, condition)
        todo = reproduce.runs_to_evaluate(out, runs, condition.settings(trials).recorded())
        if not todo:
            print(f"task {task}, {condition.name}: every trained run is evaluated, kept", flush=True)
            continue
        args = ["evaluate", "--task", task, "--trials", str(trials), "--starts", "task", *condition.options()]
        for run in todo:
            args += ["--run", str(run)]
        reproduce.distnav_merged(out, *args, finish=reproduce.fingerprint_stamp(todo))


def train(task: str) -> None:
    for spec, _ in study(task):
        if spec.variant == NOISE_VARIANT:
            reproduce.train(spec, BUDGETS[task], reproduce.RESOLUTION)
            reproduce.build_db(spec)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.robustness", description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=list(SEEDS), choices=list(SEEDS))
    p.add_argument("--trials", type=int, default=200, help="trials per run and condition (default 200)")
    p.add_argument("--results", type=Path, default=OUT)
    p.add_argument("--stages", nargs="+", default=["evaluate", "report"], choices=STAGES,
                   help="what to do (default: evaluate report; train trains the noise runs)")
    args = p.parse_args(argv)
    def each(stage: Callable[[str], None]) -> Callable[[], None]:
        def every_task() -> None:
            for task in args.tasks:
                stage(task)
        return every_task

    status = exit_status("robustness", lambda: run_stages(args.stages, {
        "train": each(train), "evaluate": each(lambda task: evaluate(task, args.trials, args.results))}))
    if status:
        return status
    if "report" in args.stages:
        from experiments.report.robustness import write_robustness_report

        print(f"wrote {write_robustness_report(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
