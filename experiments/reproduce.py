"""`make reproduce`: the paper's Table II, Table III and Fig. 11–12 on this machine, written to experiments/results/.

For each task (1, 2 and the real environment of Table III), profile and seed it trains three runs
with the same wall-clock budget and the same number of worker processes — the regional method with
the auxiliary task, without it, and the plain A3C baseline — keeping a checkpoint every minute;
then builds each run's database and selector, evaluates every run of a task from the task's start
(100 trials each, plus the shortest-path oracle and uniform random rows), again from 100 random
starts anywhere in the task (the same for every run), evaluates each kept checkpoint from the start
(20 trials: whole-route success against training time), and writes ``experiments/results/REPORT.md``
from what the evaluations wrote.

It drives the same commands a user types (``distnav train``, ``build-db``, ``evaluate``), and every
stage skips what is already done: a run that has its budget is kept, an interrupted one is resumed
(``distnav train --resume``), a selector older than its checkpoint is rebuilt, a run evaluated with
the same settings, checkpoint and selector is kept, a curve whose checkpoints are all evaluated is
kept. So a task can be run on its own (``--tasks 2``); the evaluation JSON keeps the rows of runs
evaluated earlier with the same settings, and the report merges every task that has results.

    python -m experiments.reproduce                       # every task and profile, the defaults (3.9 h of training)
    python -m experiments.reproduce --tasks 1 --profiles sparse --budget 3m --stages train db
    python -m experiments.reproduce --tasks 2 --profiles sparse --methods regional \
        --regions experiments/regions/task2-split-hall.yaml --variant split-hall   # a variant beside the matrix
    python -m experiments.reproduce --tasks 3 --profiles shaped --methods regional \
        --train-extra "--rebalance 0.9" --variant rebalance     # compute moved to the regions still learning
    python -m experiments.reproduce --stages report       # only rewrite REPORT.md from the JSON files
"""

from __future__ import annotations

import argparse
import hashlib
import json
import shlex
import shutil
import sys
import tempfile
import time
from collections.abc import Callable, Sequence
from pathlib import Path

from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.nav import SMOOTH_K, STARTS
from distnav.nav.settings import EvaluationSettings
from distnav.runs import RunDir
from distnav.train_config import parse_duration, setting
from experiments.commands import distnav
from experiments.common import RESOLUTION, STAGES, exit_status, profile_settings, run_stages, selector_of
from experiments.matrix import METHODS, budget_options, PROFILE_ORDER, RESULTS, RunSpec, results_json, run_parts, trajectories_png
from experiments.report import write_report

TASKS = ("1", "2", "3", "real")
DEFAULT_TASKS = ("1", "2", "real")
"""What a bare `make reproduce` runs; Task 3 (the large office floor, ≈ 1 h a run) is asked for by name."""
TASK3_METHODS = ("regional", "a3c")
"""Task 3's methods unless --methods says otherwise: the question there is regions against one model."""


def parse_args(argv: list[str] | None = None) -> argparse.Namespace:
    p = argparse.ArgumentParser(prog="python -m experiments.reproduce", description=__doc__.split("\n\n")[0])
    p.add_argument("--tasks", nargs="+", default=list(DEFAULT_TASKS), choices=TASKS,
                   help="tasks to run (default: 1 2 real; real is the paper's Table III; 3 is the large office floor)")
    p.add_argument("--profiles", nargs="+", default=list(PROFILE_ORDER), choices=PROFILE_ORDER,
                   help=f"training profiles (default: all, in this order: {' '.join(PROFILE_ORDER)}; shaped is "
                        "distnav train's default, paper is the paper's Eq. 1 setting)")
    p.add_argument("--methods", nargs="+", choices=METHODS,
                   help=f"methods to train (default: {' '.join(METHODS)}; on Task 3 {' '.join(TASK3_METHODS)}, whose "
                        "question is regions against one model: the decoder's ablation is Tasks 1, 2 and real's)")
    p.add_argument("--budget", default="8m",
                   help="wall-clock training budget of every run on Tasks 1 and 2 (default 8m: 27 runs, 3.6 h of training "
                        "before their curves)")
    p.add_argument("--real-budget", default="2m",
                   help="the budget of every run on the real environment (Table III: 2 regions, 1 m steps; default 2m)")
    p.add_argument("--task3-budget", default="45m",
                   help="the budget of every run on Task 3, the 12-region office floor (default 45m)")
    p.add_argument("--resolution", type=int, default=RESOLUTION,
                   help=f"image size (default {RESOLUTION}, the CPU profile)")
    p.add_argument("--seeds", type=int, default=2, help="seeds per configuration on Task 1 (default 2)")
    p.add_argument("--task2-seeds", type=int, default=1, help="seeds per configuration on Task 2 and real (default 1)")
    p.add_argument("--first-seed", type=int, default=1,
                   help="train and evaluate seeds from this one up to --seeds (--task2-seeds): more seeds beside runs "
                        "that live on another machine (default 1)")
    p.add_argument("--checkpoint-every", type=parse_duration, default=60.0,
                   help="keep a checkpoint of every run this often (default 1m), for the success-against-time figure")
    p.add_argument("--regions", default="task",
                   help="the regional methods' regions: 'task' (the task's own) or a regions YAML; give a --variant with a file")
    p.add_argument("--train-extra", default="",
                   help="more `distnav train` options for the variant's runs, e.g. '--rebalance 0.9' (needs a --variant)")
    p.add_argument("--variant", default="",
                   help="a label for runs that differ from the matrix (e.g. split-hall): their folders are <profile>-<variant>")
    p.add_argument("--trials", type=int, default=100, help="evaluation trials per run (default 100)")
    p.add_argument("--curve-trials", type=int, default=20,
                   help="trials per kept checkpoint in the success-against-time figure (default 20)")
    p.add_argument("--curve-every", type=int, default=1,
                   help="evaluate every N-th kept checkpoint, and the last, in that figure (default 1: each; e.g. 10 "
                        "for Task 3's 90-minute runs)")
    p.add_argument("--smooth-k", type=int, default=SMOOTH_K,
                   help=f"regional runs act with the majority of the selector's last k answers (default {SMOOTH_K}; "
                        "1: the paper's per-frame choice)")
    p.add_argument("--starts", nargs="+", default=list(STARTS), choices=STARTS,
                   help="evaluations to run: from the task's start (Table II) and from random starts (default: both)")
    p.add_argument("--runs", type=Path, default=Path("runs/reproduce"), help="where the runs go (not committed)")
    p.add_argument("--results", type=Path, default=RESULTS, help="where REPORT.md, the JSON and figures go")
    p.add_argument("--stages", nargs="+", default=list(STAGES), choices=STAGES, help="what to do (default: all)")
    p.add_argument("--selected-only", action="store_true",
                   help="evaluate (and curve) only the runs of --profiles and --variant, not every trained run of "
                        "the task (its noise-trained and any-goal folders, say)")
    args = p.parse_args(argv)
    if args.first_seed < 1:
        p.error(f"--first-seed: expected a whole number of at least 1, got {args.first_seed}")
    if args.curve_every < 1:
        p.error(f"--curve-every: expected a whole number of at least 1, got {args.curve_every}")
    return args


def budget_of(args: argparse.Namespace, task: str) -> str:
    """The training budget of a task's runs."""
    return {"real": args.real_budget, "3": args.task3_budget}.get(task, args.budget)


def matrix(args: argparse.Namespace, task: str) -> list[RunSpec]:
    seeds = args.seeds if task == "1" else args.task2_seeds
    if (args.regions != "task" or args.train_extra) and not args.variant:
        raise SystemExit("reproduce: --regions FILE and --train-extra need a --variant name (the runs' folders must "
                         "differ from the matrix's)")
    extra = tuple(shlex.split(args.train_extra))
    methods = args.methods or (TASK3_METHODS if task == "3" else METHODS)
    return [RunSpec(task, profile, method, seed, args.runs, variant=args.variant, regions=args.regions, extra=extra)
            for profile in args.profiles for seed in range(args.first_seed, seeds + 1) for method in methods]


def trained_seconds(run: Path) -> float | None:
    """Wall time a run's last checkpoint has trained for (None: no loadable checkpoint)."""
    return _trained(run, "elapsed_s")


def trained_frames(run: Path) -> int | None:
    """Frames a run's last checkpoint has trained on (None: no loadable checkpoint)."""
    done = _trained(run, "frames")
    return None if done is None else int(done)


def _trained(run: Path, counter: str) -> float | None:
    """A counter of the run's checkpoint.pt; None: no checkpoint. One that cannot be read is refused (a
    DistnavError naming it), never taken for untrained: that would train over it with --force."""
    folder = RunDir(run)
    if not folder.is_trained():
        return None
    try:
        return float(folder.read_checkpoint().counters.get(counter, 0.0))
    except DistnavError as err:
        raise DistnavError(f"{err}; the study does not train over a run it cannot read: move {run} away (or "
                           "delete it) to train it again") from None


def profile_changes(run: Path, profile: str, options: Sequence[str] = ()) -> list[str]:
    """The fields of ``profile`` whose current value differs from the one ``run`` was trained with; a field
    that the run's own `distnav train` ``options`` set (a variant's --train-extra, e.g. ``--lr 3e-4``) is the
    run's, not a change."""
    try:
        cfg, _, _ = RunDir(run).read_config()
    except DistnavError:
        return []  # no readable config: trained_seconds decides
    given = {o[2:].removeprefix("no-").replace("-", "_") for o in options if o.startswith("--")}
    return [f"{k} {setting(cfg, k)} → {v}" for k, v in sorted(profile_settings(profile).items())
            if k not in given and setting(cfg, k) != v]


def train(spec: RunSpec, budget: str, resolution: int, checkpoint_every: float | None = None) -> None:
    changes = profile_changes(spec.path, spec.profile, spec.extra) if RunDir(spec.path).is_trained() else []
    if changes:
        print(f"\n{spec.path}: the '{spec.profile}' profile has changed since this run ({', '.join(changes)}); "
              "retraining", flush=True)
    train_to_budget(spec.path, budget, spec.train_args(budget, resolution, checkpoint_every), retrain=bool(changes))


def train_to_budget(run: Path, budget: str, train_args: Sequence[str], retrain: bool = False,
                    launch: Callable[..., None] | None = None) -> None:
    """Bring ``run`` to its ``budget`` (a duration, or a frame count: :func:`budget_options`): keep it if it has
    trained that long, resume it if it stopped short, else (new, stopped before its first checkpoint, or
    ``retrain``) `distnav TRAIN_ARGS --force`. (`distnav train --resume` of a finished run exits 2: a study must
    not call it.) ``launch(*args)`` runs `distnav ARGS` (one machine: :func:`experiments.commands.distnav`;
    several ranks: under torchrun, experiments.distributed; None: the former)."""
    launch = launch or distnav
    frames = budget.isdigit()
    done = trained_frames(run) if frames else trained_seconds(run)
    if done is None or retrain:
        launch(*train_args, "--force")
        return
    trained = f"{done:,} frames" if frames else f"{done:.0f} s"
    if done < (int(budget) if frames else parse_duration(budget) - 1.0):
        print(f"\n{run}: trained {trained} of {budget}; resuming", flush=True)
        launch("train", "--resume", str(run), *budget_options(budget))
    else:
        print(f"{run}: trained ({trained}), kept", flush=True)


def build_db(spec: RunSpec) -> None:
    """`distnav build-db` of a trained regional run whose selector is missing or older than its checkpoint."""
    run = RunDir(spec.path)
    if spec.method == "a3c" or not run.is_trained():
        return  # one model over the whole task: no selector; or nothing trained yet
    if run.selector.is_file() and run.selector.stat().st_mtime >= run.checkpoint.stat().st_mtime:
        print(f"{run.root}: selector up to date, kept", flush=True)
        return
    distnav("build-db", "--run", str(run.root), "--selector", selector_of(spec.profile))


def trained_runs(root: Path, task: str, groups: list[str] | None = None) -> list[Path]:
    """Every run of ``task`` under ``root`` that has a checkpoint, whichever command trained it, ordered
    by profile, seed and method: the evaluation and the report merge whatever exists. ``groups``: only the
    runs in these profile folders (``sparse``, ``sparse-gaussian``: :func:`selected_groups`)."""
    def key(run: Path):
        profile, method, seed = run_parts(run)
        order = METHODS.index(method) if method in METHODS else len(METHODS)
        return profile, int(seed) if seed.isdigit() else 0, order, run.name

    return sorted((run for run in (root / f"task{task}").glob("*/*")
                   if RunDir(run).is_trained() and (groups is None or run.parent.name in groups)), key=key)


def selected_groups(args: argparse.Namespace) -> list[str] | None:
    """With ``--selected-only``, the profile folders the invocation names (``--profiles``, each with its
    ``--variant``): the evaluate and curve stages then leave the task's other runs alone; else None (all)."""
    if not args.selected_only:
        return None
    return [f"{profile}-{args.variant}" if args.variant else profile for profile in args.profiles]


def merge_results(path: Path, new: dict, finish: Callable[[dict], object] | None = None) -> dict:
    """``new`` (a JSON of ``distnav evaluate`` or of the curve stage) with the runs of the ``path`` it
    replaces that ``new`` did not evaluate, if they were evaluated with the same settings: runs trained
    in an earlier session, whose folders are gone, keep their rows. ``finish`` may amend the merged JSON
    before it is written (atomically, once); → the merged JSON."""
    old = json.loads(path.read_text()) if path.is_file() else {}
    merged = dict(new)
    # Rows by run folder, not by the method an evaluation of one run per method names them by: another
    # run's old row of that method stays.
    merged["runs"] = {entry.get("run", name) if isinstance(entry, dict) else name: entry
                      for name, entry in new.get("runs", {}).items()}
    if old.get("settings") == new.get("settings"):
        # A run is the same run under another name (an evaluation names runs by method, or by folder when
        # two share a method): its new row takes the old one's place, so the rows keep the order in which the
        # runs were first evaluated; runs new to the file come last.
        fresh, rows = merged["runs"], {}
        for name, entry in old.get("runs", {}).items():
            again = next((key for key in (name, entry.get("run", name)) if key in fresh), None)
            if again is None:
                rows[name] = entry
            else:
                rows[again] = fresh[again]
        merged["runs"] = {**rows, **{name: entry for name, entry in fresh.items() if name not in rows}}
    if finish is not None:
        finish(merged)
    text = json.dumps(merged, indent=2) + "\n"
    atomic_write(path, lambda tmp: tmp.write_text(text))
    return merged


def distnav_merged(out: Path, *args: str, finish: Callable[[dict], object] | None = None) -> dict:
    """``distnav ARGS --json TMP`` (evaluate or curve), merged into ``out`` (:func:`merge_results`)."""
    with tempfile.TemporaryDirectory() as tmp:
        fresh = Path(tmp) / out.name
        distnav(*args, "--json", str(fresh))
        return merge_results(out, json.loads(fresh.read_text()), finish)


def fingerprint(run: Path) -> str:
    """What an evaluation of ``run`` depends on besides its settings: the bytes of its checkpoint and of its
    selector (where it has one), as a short sha256."""
    digest = hashlib.sha256()
    for path in (RunDir(run).checkpoint, RunDir(run).selector):
        if path.is_file():
            digest.update(path.name.encode())
            with path.open("rb") as f:
                for block in iter(lambda: f.read(1 << 20), b""):
                    digest.update(block)
    return digest.hexdigest()[:16]


def evaluation_settings(trials: int, smooth_k: int, start: str) -> dict:
    """The settings ``distnav evaluate`` writes for the stage's command line (its other options at their
    defaults): :meth:`EvaluationSettings.recorded`, the very dict the CLI writes."""
    return EvaluationSettings(trials=trials, smooth_k=smooth_k, starts=start).recorded()


def runs_to_evaluate(path: Path, runs: list[Path], settings: dict) -> list[Path]:
    """The ``runs`` whose row in the results JSON ``path`` is missing, from other settings, or of another
    checkpoint or selector (:func:`fingerprint`); the others' rows stand."""
    old = json.loads(path.read_text()) if path.is_file() else {}
    if old.get("settings") != settings:
        return list(runs)
    done = {entry.get("run"): entry.get("fingerprint") for entry in old.get("runs", {}).values()}
    return [run for run in runs if done.get(str(run)) != fingerprint(run)]


def fingerprint_stamp(runs: Sequence[Path]) -> Callable[[dict], None]:
    """A ``finish`` for :func:`distnav_merged` that writes each of ``runs``' :func:`fingerprint` into its
    row, taken now, before the evaluation (a training may still write a checkpoint meanwhile)."""
    prints = {str(run): fingerprint(run) for run in runs}

    def stamp(merged: dict) -> None:
        for entry in merged["runs"].values():
            if entry.get("run") in prints:
                entry["fingerprint"] = prints[entry["run"]]

    return stamp


def evaluate(task: str, root: Path, trials: int, results: Path, starts: list[str], smooth_k: int = SMOOTH_K,
             groups: list[str] | None = None) -> None:
    """Table II of every trained run of ``task`` (from its start and from random starts; ``groups``: of those
    profile folders only) that is not evaluated yet (:func:`runs_to_evaluate`), merged into the results JSON
    (:func:`merge_results`), and those runs' trajectories from the start (:func:`keep_trajectories`)."""
    trained = trained_runs(root, task, groups)
    if not trained:
        print(f"task {task}: no trained runs to evaluate", flush=True)
        return
    results.mkdir(parents=True, exist_ok=True)
    for start in starts:
        out = results_json(results, task, start)
        runs = runs_to_evaluate(out, trained, evaluation_settings(trials, smooth_k, start))
        for run in sorted(set(trained) - set(runs)):
            print(f"{run}: evaluated from {start} starts with this checkpoint and selector, kept", flush=True)
        if not runs:
            continue
        stamp = fingerprint_stamp(runs)
        args = ["evaluate", "--task", task, "--trials", str(trials), "--starts", start, "--smooth-k", str(smooth_k)]
        for run in runs:
            args += ["--run", str(run)]
        if start != "task":
            distnav_merged(out, *args, finish=stamp)
            continue
        with tempfile.TemporaryDirectory() as tmp:  # the runs' first 20 trajectories on the map, one panel per run
            figure = Path(tmp) / "trajectories.png"
            merged = distnav_merged(out, *args, "--plot", str(figure),
                                    finish=lambda merged: (stamp(merged),
                                                           keep_trajectories(results, task, runs, merged, figure)))
            drop_unnamed_trajectories(results, task, merged)


def keep_trajectories(results: Path, task: str, runs: list[Path], merged: dict, figure: Path) -> Path:
    """Keep ``figure`` (the trajectories of ``runs``, just evaluated) beside the results: as
    task<N>_trajectories.png when the merged JSON holds no other runs, else under the runs' own name, so
    that the figure of runs evaluated in an earlier session (whose folders are gone) is kept; each row of
    ``merged`` for ``runs`` names it (``trajectories``). → the path."""
    evaluated = {str(run) for run in runs}
    earlier = [e for e in merged["runs"].values() if e.get("run") not in evaluated]
    out = trajectories_png(results, task, runs if earlier else None)
    atomic_write(out, lambda tmp: shutil.copyfile(figure, tmp))
    for entry in merged["runs"].values():
        if entry.get("run") in evaluated:
            entry["trajectories"] = out.name
    return out


def drop_unnamed_trajectories(results: Path, task: str, merged: dict) -> None:
    """Remove the per-run trajectory figures that no row of ``merged`` (as written) names any more."""
    named = {e.get("trajectories", trajectories_png(results, task).name) for e in merged["runs"].values()}
    for stale in results.glob(f"task{task}_trajectories_*.png"):
        if stale.name not in named:
            stale.unlink()


def curve(task: str, root: Path, trials: int, results: Path, smooth_k: int = SMOOTH_K, every: int = 1,
          groups: list[str] | None = None) -> None:
    """Whole-route success of every (``every`` N: every N-th, and the last) kept checkpoint of every trained run
    (``groups``: of those profile folders only; `distnav curve`), merged into RESULTS/task<N>-curve.json; a run
    whose checkpoints are all there already is skipped."""
    from distnav.nav.curve import checkpoint_files

    out = results_json(results, task, "curve")
    settings = EvaluationSettings(trials=trials, smooth_k=smooth_k).curve_recorded()
    done = json.loads(out.read_text()) if out.is_file() else {}
    done = done.get("runs", {}) if done.get("settings") == settings else {}
    for run in trained_runs(root, task, groups):
        names = [p.name for p in checkpoint_files(run, every)]
        if [p["checkpoint"] for p in done.get(str(run), {}).get("points", [])] == names:
            print(f"{run}: curve up to date, kept", flush=True)
            continue
        distnav_merged(out, "curve", "--task", task, "--run", str(run), "--trials", str(trials),
                       "--smooth-k", str(smooth_k), "--every", str(every))


def record_command(results: Path, tasks: list[str], argv: list[str]) -> None:
    """Append this invocation to RESULTS/commands.txt, which the report quotes for each task."""
    results.mkdir(parents=True, exist_ok=True)
    line = shlex.join(["python", "-m", "experiments.reproduce", *argv])
    path = results / "commands.txt"
    lines = path.read_text().splitlines() if path.is_file() else []
    for task in tasks:
        entry = f"task{task}: {line}"
        if entry not in lines:
            lines.append(entry)
    path.write_text("\n".join(lines) + "\n")


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parse_args(argv)
    started = time.perf_counter()
    if set(args.stages) & {"train", "db", "evaluate", "curve"}:
        record_command(args.results, args.tasks, argv)

    def every_task() -> None:
        for task in args.tasks:
            specs = matrix(args, task)

            def train_all() -> None:
                for spec in specs:
                    train(spec, budget_of(args, task), args.resolution, args.checkpoint_every)

            def build_all() -> None:
                for spec in specs:
                    build_db(spec)

            run_stages(args.stages, {
                "train": train_all,
                "db": build_all,
                "evaluate": lambda: evaluate(task, args.runs, args.trials, args.results, args.starts, args.smooth_k,
                                             selected_groups(args)),
                "curve": lambda: curve(task, args.runs, args.curve_trials, args.results, args.smooth_k,
                                       args.curve_every, selected_groups(args))})

    status = exit_status("reproduce", every_task)
    if status:
        return status
    if "report" in args.stages:
        path = write_report(args)
        print(f"wrote {path}")
    print(f"\nreproduce finished in {(time.perf_counter() - started) / 60:.1f} min", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
