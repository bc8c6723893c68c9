"""The robustness study (issue 43): route policies trained on the lattice and trained under noise, evaluated under
continuous motion with actuation and odometry noise (distnav.world.motion), regional against A3C, on Tasks 1 and 2
and the real environment (beside the paper's real robot, Table III); and the any-goal runs of Tasks 1, 2 and 3 (goals
relative to the robot, read from its dead-reckoned pose; trained on the lattice, and on Tasks 1 and 3 under gaussian
noise) with and without re-localisation.

The study is a spec and the reproduce engine: the runs are the reproduce matrix's (``runs/reproduce``: the lattice
rows of REPORT.md, the ``<profile>-gaussian`` variant trained with ``--motion continuous --actuation-noise
gaussian``, the real environment's ``robot`` variant trained under the robot model at × 1 (ROBOT_TRAINING), and
Task 2's ``robot-0.5`` and ``robot-0.5-dense`` variants, trained under the robot model seeing the
lattice's views and the denser ones: experiments.conditions.VIEWS_TRAINING), each condition one ``distnav evaluate --motion continuous --actuation-noise MODEL --noise-multiplier X``
over every run of a task, merged into ``experiments/results/robustness/task<N>-<model>-<x>.json`` and kept while the
checkpoint, the selector and the settings are the same (:func:`experiments.reproduce.runs_to_evaluate`); the report
(experiments/report/robustness.py) is generated from those files.

    python -m experiments.robustness                          # evaluate what is trained, then the report
    python -m experiments.robustness --stages report
    python -m experiments.robustness --stages train           # train the noise runs first (1.6-1.7M frames each)
    python -m experiments.robustness --tasks 1 --conditions gaussian-1 --no-anygoal   # one column of one task
    python -m experiments.robustness --no-routes --anygoal-tasks 3 --stages train evaluate report
        # Task 3's runs: 2.5M frames on the lattice (the older recipe, seed 1; the defaults, seed 3), 5M under noise
        # (the older recipe, seeds 1 and 2; the defaults, seed 3) (the report gives each one's minutes)

A run trained under noise is a reproduce variant; the train stage runs (and resumes) them:

    python -m experiments.reproduce --tasks 2 --profiles sparse --methods regional --task2-seeds 3 --first-seed 2 \\
        --budget 1700000 --variant gaussian --train-extra "--motion continuous --actuation-noise gaussian" \\
        --stages train db
    python -m experiments.reproduce --tasks real --profiles sparse --methods regional a3c --task2-seeds 2 --first-seed 2 \\
        --real-budget 300000 --variant robot --train-extra "--motion continuous --actuation-noise robot" --stages train db
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

from experiments import anygoal, reproduce
from experiments.commands import distnav
from experiments.common import exit_status, run_stages
from experiments.conditions import (ANYGOAL_CONDITIONS, ANYGOAL_PARTS, BUDGETS, CONDITIONS, NOISE_VARIANT,
                                   ROBOT_VARIANT, SEEDS, VIEWS_TRAINING, AnyGoalPart, AnyGoalRun, condition_json, study)
from experiments.matrix import RESULTS
from experiments.report.robustness import write_robustness_report

OUT = RESULTS / "robustness"
STAGES = ("train", "evaluate", "report")


def finished(run: Path, budget: str) -> bool:
    """Whether the run in folder ``run`` has trained its frame ``budget`` (a run still training is not evaluated)."""
    done = reproduce.trained_frames(run)
    return done is not None and done >= int(budget)


def evaluate(task: str, trials: int, results: Path, only: tuple[str, ...] | None = None) -> None:
    """Each condition's evaluation (``only``: the conditions of these names) of the task's runs that have trained
    their budget and have not been evaluated under it with this checkpoint and selector (the reproduce engine's
    rule), merged into its JSON."""
    results.mkdir(parents=True, exist_ok=True)
    trained = [(spec, conditions) for spec, conditions in study(task) if finished(spec.path, BUDGETS[task])]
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


def episodes_file(part: AnyGoalPart) -> Path:
    """The part's fixed episodes (drawn once, `distnav episodes`; derived, so under runs/)."""
    path = part.episodes_path
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        distnav("episodes", "--task", part.task, "--count", str(part.episodes), "--seed", "0", "--out", str(path))
    return path


def evaluate_anygoal(results: Path, parts: tuple[AnyGoalPart, ...] = ANYGOAL_PARTS) -> None:
    """Each part's trained runs over its fixed episodes under each of :data:`ANYGOAL_CONDITIONS`, kept like the
    routes'."""
    for part in parts:
        runs = [run for run in part.runs if finished(run.path, run.budget)]
        if not runs:
            print(f"task {part.task} any goal: no run has trained its budget yet", flush=True)
            continue
        results.mkdir(parents=True, exist_ok=True)
        for run in runs:
            build_anygoal_db(run)
        episodes = episodes_file(part)
        for condition in ANYGOAL_CONDITIONS:
            out = part.json(results, condition)
            settings = condition.settings(part.episodes, episodes=str(episodes)).recorded()
            todo = reproduce.runs_to_evaluate(out, [run.path for run in runs], settings)
            evaluate_into(out, todo, f"task {part.task} any goal, {condition.name}",
                          ["evaluate", "--task", part.task, "--episodes", str(episodes), "--no-references",
                           *condition.options()])


def build_anygoal_db(run: AnyGoalRun) -> None:
    """The run's selector and database (a reproduce run by its engine's rule; an any-goal study run by that
    study's: built once, where missing)."""
    if run.spec is not None:
        reproduce.build_db(run.spec)
    else:
        anygoal.build_db(run.path, "shaped")


def train_anygoal(parts: tuple[AnyGoalPart, ...] = ANYGOAL_PARTS) -> None:
    for part in parts:
        for run in part.runs:
            if run.spec is not None:
                reproduce.train(run.spec, run.budget, reproduce.RESOLUTION)
            else:
                anygoal.main([*run.anygoal_args, "--stages", "train"])
            build_anygoal_db(run)


def train(task: str) -> None:
    for spec, _ in study(task):
        if spec.variant in (NOISE_VARIANT, ROBOT_VARIANT) or spec.variant in VIEWS_TRAINING:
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
                   help="leave out the any-goal part (Tasks " + " and ".join(p.task for p in ANYGOAL_PARTS)
                        + ", with and without re-localisation)")
    p.add_argument("--no-routes", dest="routes", action="store_false",
                   help="leave out the route part (--tasks): the any-goal part alone")
    p.add_argument("--anygoal-tasks", nargs="+", default=[part.task for part in ANYGOAL_PARTS],
                   choices=[part.task for part in ANYGOAL_PARTS],
                   help="the any-goal part's tasks (default: every one; Task 3's noise run trains 5,000,000 frames)")
    p.add_argument("--stages", nargs="+", default=["evaluate", "report"], choices=STAGES,
                   help="what to do (default: evaluate report; train trains the noise runs)")
    args = p.parse_args(argv)
    anygoal_parts = tuple(part for part in ANYGOAL_PARTS if part.task in args.anygoal_tasks)

    def each(stage: Callable[[str], None]) -> Callable[[], None]:
        def every_task() -> None:
            for task in args.tasks if args.routes else ():
                stage(task)
        return every_task

    def train_all() -> None:
        each(train)()
        if args.anygoal:
            train_anygoal(anygoal_parts)

    def evaluate_all() -> None:
        each(lambda task: evaluate(task, args.trials, args.results, args.conditions and tuple(args.conditions)))()
        if args.anygoal:
            evaluate_anygoal(args.results, anygoal_parts)

    status = exit_status("robustness", lambda: run_stages(args.stages, {"train": train_all, "evaluate": evaluate_all}))
    if status:
        return status
    if "report" in args.stages:
        print(f"wrote {write_robustness_report(args.results)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
