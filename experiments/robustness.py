"""The robustness study (issue 43): route policies trained on the lattice and trained under noise, evaluated under
continuous motion with actuation and odometry noise (distnav.world.motion), regional against A3C, on Tasks 1 and 2
and the real environment (beside the paper's real robot, Table III); and an any-goal run of Task 1 (goals relative
to the robot, read from its dead-reckoned pose) with and without re-localisation.

The study is a spec and the reproduce engine: the runs are the reproduce matrix's (``runs/reproduce``: the lattice
rows of REPORT.md, the ``<profile>-gaussian`` variant trained with ``--motion continuous --actuation-noise
gaussian``, and Task 2's ``robot-0.5`` and ``robot-0.5-dense`` variants, trained under the robot model seeing the
lattice's views and the denser ones: experiments.conditions.VIEWS_TRAINING), each condition one ``distnav evaluate --motion continuous --actuation-noise MODEL --noise-multiplier X``
over every run of a task, merged into ``experiments/results/robustness/task<N>-<model>-<x>.json`` and kept while the
checkpoint, the selector and the settings are the same (:func:`experiments.reproduce.runs_to_evaluate`); the report
(experiments/report/robustness.py) is generated from those files.

    python -m experiments.robustness                          # evaluate what is trained, then the report
    python -m experiments.robustness --stages report
    python -m experiments.robustness --stages train           # train the noise runs first (1.6-1.7M frames each)
    python -m experiments.robustness --tasks 1 --conditions gaussian-1 --no-anygoal   # one column of one task

A run trained under noise is a reproduce variant; the train stage runs (and resumes) them:

    python -m experiments.reproduce --tasks 2 --profiles sparse --methods regional --task2-seeds 3 --first-seed 2 \\
        --budget 1700000 --variant gaussian --train-extra "--motion continuous --actuation-noise gaussian" \\
        --stages train db
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from experiments import reproduce
from experiments.commands import distnav
from experiments.common import exit_status, run_stages
from experiments.conditions import (ANYGOAL_BUDGET, ANYGOAL_CONDITIONS, ANYGOAL_EPISODES, ANYGOAL_TASK, BUDGETS,
                                   CONDITIONS, NOISE_VARIANT, ROOT, SEEDS, VIEWS_TRAINING, anygoal_json, anygoal_study,
                                   condition_json, study)
from experiments.matrix import RESULTS, RunSpec
from experiments.report.robustness import write_robustness_report

OUT = RESULTS / "robustness"
STAGES = ("train", "evaluate", "report")


def finished(spec: RunSpec, budget: str) -> bool:
    """Whether ``spec`` has trained its frame ``budget`` (a run still training is not evaluated)."""
    done = reproduce.trained_frames(spec.path)
    return done is not None and done >= int(budget)


def evaluate(task: str, trials: int, results: Path, only: tuple[str, ...] | None = None) -> None:
    """Each condition's evaluation (``only``: the conditions of these names) of the task's runs that have trained
    their budget and have not been evaluated under it with this checkpoint and selector (the reproduce engine's
    rule), merged into its JSON."""
    results.mkdir(parents=True, exist_ok=True)
    trained = [(spec, conditions) for spec, conditions in study(task) if finished(spec, BUDGETS[task])]
    for spec, _ in trained:
        reproduce.build_db(spec)  # its selector, unless one newer than its checkpoint is there
    for condition in CONDITIONS:
        if only is not None and condition.name not in only:
            continue
        runs = [spec.path for spec, conditions in trained if condition in conditions]
        out = condition_json(results, task, condition)
        todo = reproduce.runs_to_evaluate(out, runs, condition.settings(trials).recorded())
        evaluate_into(out, todo, f"task {task}, {condition.name}",
                      ["evaluate", "--task", task, "--trials", str(trials), "--starts", "task", "--no-references",
                       *condition.options()])


def evaluate_into(out: Path, todo: list[Path], what: str, args: list[str]) -> None:
    """`distnav ARGS --run R...` over the runs ``todo`` still needs, merged into ``out`` with their fingerprints
    (nothing to do: say that ``what`` is kept). The study's evaluations pass ``--no-references``: the report shows
    no oracle or random row, and a random walk's trials take all of their 1,000 steps."""
    if not todo:
        print(f"{what}: every trained run is evaluated, kept", flush=True)
        return
    for run in todo:
        args = [*args, "--run", str(run)]
    reproduce.distnav_merged(out, *args, finish=reproduce.fingerprint_stamp(todo))


def episodes_file() -> Path:
    """The any-goal part's fixed episodes (drawn once, `distnav episodes`; derived, so under runs/)."""
    path = ROOT / f"task{ANYGOAL_TASK}" / f"episodes-{ANYGOAL_EPISODES}-s0.json.gz"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        distnav("episodes", "--task", ANYGOAL_TASK, "--count", str(ANYGOAL_EPISODES), "--seed", "0",
                "--out", str(path))
    return path


def evaluate_anygoal(results: Path) -> None:
    """The any-goal runs over the fixed episodes under each of :data:`ANYGOAL_CONDITIONS`, kept like the routes'."""
    runs = [spec for spec in anygoal_study() if finished(spec, ANYGOAL_BUDGET)]
    if not runs:
        print(f"task {ANYGOAL_TASK} any goal: no run has trained its budget yet", flush=True)
        return
    results.mkdir(parents=True, exist_ok=True)
    for spec in runs:
        reproduce.build_db(spec)
    episodes = episodes_file()
    for condition in ANYGOAL_CONDITIONS:
        out = anygoal_json(results, condition)
        settings = condition.settings(ANYGOAL_EPISODES, episodes=str(episodes)).recorded()
        todo = reproduce.runs_to_evaluate(out, [spec.path for spec in runs], settings)
        evaluate_into(out, todo, f"task {ANYGOAL_TASK} any goal, {condition.name}",
                      ["evaluate", "--task", ANYGOAL_TASK, "--episodes", str(episodes), "--no-references",
                       *condition.options()])


def train_anygoal() -> None:
    for spec in anygoal_study():
        reproduce.train(spec, ANYGOAL_BUDGET, reproduce.RESOLUTION)
        reproduce.build_db(spec)


def train(task: str) -> None:
    for spec, _ in study(task):
        if spec.variant == NOISE_VARIANT or spec.variant in VIEWS_TRAINING:
            reproduce.train(spec, BUDGETS[task], reproduce.RESOLUTION)
            reproduce.build_db(spec)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.robustness", description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=list(SEEDS), choices=list(SEEDS))
    p.add_argument("--trials", type=int, default=200, help="trials per run and condition (default 200)")
    p.add_argument("--results", type=Path, default=OUT)
    p.add_argument("--conditions", nargs="+", choices=[c.name for c in CONDITIONS], default=None,
                   help="evaluate the routes under these conditions only (default: every one; a failing trial under "
                        "the robot model takes all 1,000 steps, so one such condition can take most of an hour)")
    p.add_argument("--no-anygoal", dest="anygoal", action="store_false",
                   help=f"leave out the any-goal part (Task {ANYGOAL_TASK}, with and without re-localisation)")
    p.add_argument("--stages", nargs="+", default=["evaluate", "report"], choices=STAGES,
                   help="what to do (default: evaluate report; train trains the noise runs)")
    args = p.parse_args(argv)
    def each(stage: Callable[[str], None]) -> Callable[[], None]:
        def every_task() -> None:
            for task in args.tasks:
                stage(task)
        return every_task

    def train_all() -> None:
        each(train)()
        if args.anygoal:
            train_anygoal()

    def evaluate_all() -> None:
        each(lambda task: evaluate(task, args.trials, args.results, args.conditions and tuple(args.conditions)))()
        if args.anygoal:
            evaluate_anygoal(args.results)

    status = exit_status("robustness", lambda: run_stages(args.stages, {"train": train_all, "evaluate": evaluate_all}))
    if status:
        return status
    if "report" in args.stages:
        print(f"wrote {write_robustness_report(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
