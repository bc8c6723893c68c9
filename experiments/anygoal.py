"""Any-goal navigation, measured: one `--goals any` training per building, then any room → any room.

For each task it trains (resumable: a run with its budget is kept, an interrupted one resumed) the regional
method with ``--goals any`` and, as the baseline, A3C with ``--goals any`` (one model on random starts and
random goals at the same budget), builds the regional run's selector, draws the task's fixed episodes
(`distnav episodes`, seeded: the same file every time, so it is not committed), and evaluates every run —
these two, and the route-trained runs of `make reproduce` where their folders exist — over those episodes
(success, SPL, Soft-SPL, distance left, hits, by doors on the shortest path) and on the task's own route
from its start. The report, experiments/results/anygoal/REPORT.md, is written from those JSON files only
(experiments/report/anygoal.py).

    python -m experiments.anygoal --tasks 3                       # Task 3: 90 min a run, 500 episodes
    python -m experiments.anygoal --tasks 1 2 --methods regional  # the regional runs only, 8 min each
    python -m experiments.anygoal --tasks 1 --methods regional --budget 1000000  # a frame budget: any machine alike
    python -m experiments.anygoal --tasks 3 --profiles sparse     # under the paper's reward
    python -m experiments.anygoal --tasks 3 --methods regional --train-extra "--rebalance 0.9" --variant rebalance
    python -m experiments.anygoal --tasks 3 --stages evaluate report --greedy  # each step's most likely action
    python -m experiments.anygoal --tasks 3 --stages evaluate report --temperature 0.7 --after-hit turn
    python -m experiments.anygoal --stages report                 # only rewrite the report from the JSON
    python -m experiments.anygoal --tasks 3 --methods regional --variant noaux --stages evaluate report --again

A run already evaluated with its present checkpoint and selector keeps its row (the fingerprint in the JSON).
A run trains with the auxiliary decoder unless ``--train-extra`` says ``--no-aux`` (the ``noaux`` variants), and
with ``--algo a3c`` unless it names ``--algo`` (the ``ppo`` variants): the rows trained before `--goals any`
dropped the decoder and took PPO by default keep their meaning, and the same command trains the same run again.
"""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from distnav.config import GOAL_FORMATS, GOAL_FRAMES
from distnav.nav.settings import EvaluationSettings
from distnav.train_config import AFTER_HIT
from distnav.runs import RunDir
from experiments.commands import distnav
from experiments.common import RESOLUTION, exit_status, run_stages, selector_of
from experiments.report.anygoal import KINDS, actions_suffix, results_json, write_report
from experiments.reproduce import budget_options, distnav_merged, fingerprint_stamp, runs_to_evaluate, train_to_budget

STAGES = ("train", "db", "evaluate", "report")
METHODS = {"regional": "task", "a3c": "none"}
"""The any-goal runs a task gets: method → ``--regions``."""
BUDGETS = {"1": "8m", "2": "8m", "3": "90m", "real": "8m"}
"""Each task's training budget a run (Tasks 1 and 2: their usual 8 minutes; Task 3: 90)."""
EPISODES = {"1": 200, "2": 200, "3": 500, "real": 200}
"""Episodes each task is evaluated over."""
EPISODE_SEED = 0
RUNS = Path("runs/anygoal")
ROUTE_RUNS = Path("runs/reproduce")
"""Where `make reproduce` keeps its route-trained runs (runs/reproduce/task<T>/<profile>/<method>-s1)."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m experiments.anygoal", description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=["3"], choices=sorted(BUDGETS))
    p.add_argument("--profiles", nargs="+", default=["shaped"], choices=["shaped", "sparse", "paper"])
    p.add_argument("--methods", nargs="+", default=list(METHODS), choices=list(METHODS))
    p.add_argument("--budget", default=None,
                   help="Training budget a run: a duration (8m, 90m) or a frame count (1000000), which trains the "
                        "same on any machine; a frame count wants a --variant of its own (a run trained to its minutes "
                        "keeps them as a budget) [default: the task's, BUDGETS]")
    p.add_argument("--seed", type=int, default=1, help="Training seed")
    p.add_argument("--resolution", type=int, default=RESOLUTION)
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES)
    p.add_argument("--goal-frame", default="robot", choices=GOAL_FRAMES,
                   help="The heads' goal frame (`distnav train --goal-frame`; an any-goal run's default)")
    p.add_argument("--goal-format", default="polar", choices=GOAL_FORMATS,
                   help="How the goal's position enters the heads (`distnav train --goal-format`; the robot frame's "
                        "default); the global frame is always cartesian")
    p.add_argument("--train-extra", default="",
                   help="more `distnav train` options for the runs, e.g. '--rebalance 0.9' (needs a --variant)")
    p.add_argument("--variant", default="",
                   help="a label for runs trained with --train-extra: their folders are <method>-any<input>-<variant>-s<seed>")
    p.add_argument("--greedy", action="store_true",
                   help="Evaluate with each step's most likely action (`distnav evaluate --greedy`), into "
                        "task<T>-<kind>-greedy.json beside the sampled actions' results")
    p.add_argument("--temperature", type=float, default=1.0,
                   help="Evaluate with actions sampled at this temperature (`distnav evaluate --temperature`), into "
                        "task<T>-<kind>-t<T>.json beside the others")
    p.add_argument("--after-hit", choices=AFTER_HIT, default=None,
                   help="Evaluate with this after-hit rule for every run (`distnav evaluate --after-hit`), into "
                        "task<T>-<kind>[...]-<rule>.json [default: each run's own, in the plain files]")
    p.add_argument("--own-only", action="store_true",
                   help="Build and evaluate this invocation's runs alone (--methods, --variant, --seed), not the runs "
                        "without a variant and the route-trained runs beside them")
    p.add_argument("--again", action="store_true",
                   help="Evaluate this invocation's own runs (--methods, --variant, --seed) again although their rows "
                        "stand, e.g. for a metric recorded since; the route-trained runs beside them keep theirs")
    args = p.parse_args(argv)
    if args.train_extra and not args.variant:
        p.error("--train-extra needs a --variant (runs trained otherwise must not share a folder)")
    if args.goal_frame == "global":
        args.goal_format = "cartesian"
    if args.greedy and args.temperature != 1.0:
        p.error("--greedy takes the most likely action: a --temperature has nothing to sample")
    if not args.temperature > 0:
        p.error(f"--temperature: must be positive, got {args.temperature}")
    return args


GOAL_INPUTS = {("global", "cartesian"): "", ("robot", "cartesian"): "-robot", ("robot", "polar"): "-polar"}
"""The heads' goal input (frame, format) → the run folder's suffix, so runs of each are kept apart:
<method>-any<suffix>-s<seed> (the paper's global x, y; the robot's frame in x, y; in distance and bearing)."""


def run_dir(task: str, profile: str, method: str, seed: int, goal_frame: str = GOAL_FRAMES[0],
            goal_format: str = GOAL_FORMATS[0], variant: str = "") -> Path:
    label = f"{method}-any{GOAL_INPUTS[goal_frame, goal_format]}" + (f"-{variant}" if variant else "")
    return RUNS / f"task{task}" / profile / f"{label}-s{seed}"


def episodes_file(task: str) -> Path:
    return RUNS / "episodes" / f"task{task}-{EPISODES[task]}-s{EPISODE_SEED}.json.gz"


def train(task: str, profile: str, method: str, args) -> Path:
    """Train (or resume, or keep) one any-goal run; → its folder."""
    out = run_dir(task, profile, method, args.seed, args.goal_frame, args.goal_format, args.variant)
    budget = args.budget or BUDGETS[task]
    extra = shlex.split(args.train_extra)
    # The study's rows name their decoder and their update (module docstring).
    named = ([] if {"--aux", "--no-aux"} & set(extra) else ["--aux"]) + ([] if "--algo" in extra else ["--algo", "a3c"])
    train_to_budget(out, budget, [
        "train", "--task", task, "--regions", METHODS[method], "--goals", "any", "--profile", profile,
        "--resolution", str(args.resolution), *budget_options(budget), "--seed", str(args.seed),
        "--goal-frame", args.goal_frame, "--goal-format", args.goal_format, *named, *extra,
        "--out", str(out)])
    return out


def build_db(run: Path, profile: str) -> None:
    """A regional run's selector and database, built once (where the selector is missing)."""
    if not RunDir(run).selector.is_file() and "regional" in run.name:
        distnav("build-db", "--run", str(run), "--selector", selector_of(profile))


def evaluated_runs(task: str, profile: str, args) -> list[Path]:
    """This study's trained runs of ``task`` and ``profile`` (of every goal input), and the route-trained runs
    beside them."""
    runs = [run_dir(task, profile, m, args.seed, *goal_input, variant) for m in args.methods
            for goal_input in GOAL_INPUTS for variant in {"", args.variant}]
    if getattr(args, "own_only", False):  # this invocation's runs alone: its goal input and variant
        own = [run_dir(task, profile, m, args.seed, args.goal_frame, args.goal_format, args.variant)
               for m in args.methods]
        return [r for r in own if RunDir(r).checkpoint.is_file()]
    route = [ROUTE_RUNS / f"task{task}" / profile / f"{m}-s1" for m in ("regional", "a3c")]
    return [r for r in runs + route if RunDir(r).checkpoint.is_file()]


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)

    def work() -> None:
        for task in args.tasks:
            for profile in args.profiles:

                def build_dbs() -> None:
                    for r in evaluated_runs(task, profile, args):
                        build_db(r, profile)

                steps = {
                    "train": lambda: [train(task, profile, m, args) for m in args.methods],
                    "db": build_dbs,
                    "evaluate": lambda: evaluate(task, profile, args),
                }
                run_stages(args.stages, steps)
        if "report" in args.stages:
            write_report()

    return exit_status("experiments.anygoal", work)


def evaluate(task: str, profile: str, args) -> None:
    runs = evaluated_runs(task, profile, args)
    if not runs:
        print(f"experiments.anygoal: task {task}, {profile}: no trained run to evaluate", file=sys.stderr)
        return
    episodes = episodes_file(task)
    if not episodes.is_file():
        distnav("episodes", "--task", task, "--count", str(EPISODES[task]), "--seed", str(EPISODE_SEED),
                "--out", str(episodes))
    acting = {"sample": not args.greedy, "temperature": args.temperature, "after_hit": args.after_hit}
    settings = {"episodes": EvaluationSettings(trials=EPISODES[task], episodes=str(episodes), **acting),
                "route": EvaluationSettings(**acting)}
    extra = {"episodes": ["--episodes", str(episodes)], "route": []}
    options = [*(["--greedy"] if args.greedy else []),
               *(["--temperature", str(args.temperature)] if args.temperature != 1.0 else []),
               *(["--after-hit", args.after_hit] if args.after_hit else [])]
    for kind in KINDS:
        out = results_json(task, kind, actions_suffix(args.greedy, args.temperature, args.after_hit))
        todo = runs_to_evaluate(out, runs, settings[kind].recorded())
        if args.again:  # the runs this invocation trains (its methods, goal input, variant and seed)
            own = {run_dir(task, profile, m, args.seed, args.goal_frame, args.goal_format, args.variant)
                   for m in args.methods}
            todo = [r for r in runs if r in todo or r in own]
        for run in runs:
            if run not in todo:
                print(f"{run}: evaluated on the {kind} with this checkpoint and selector, kept", flush=True)
        if todo:
            distnav_merged(out, "evaluate", "--task", task, *[a for r in todo for a in ("--run", str(r))],
                           *extra[kind], *options, *(["--no-references"] if options else []),  # references: above
                           finish=fingerprint_stamp(todo))


if __name__ == "__main__":
    sys.exit(main())
