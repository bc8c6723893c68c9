"""experiments/results/robustness/REPORT.md, generated from the robustness study's evaluation JSON files
(experiments.robustness: one ``task<N>-<model>-<x>.json`` a condition) and, for the multiplier-0 check, the lattice
evaluation of the same runs (experiments/results/task<N>.json). Load, decide, render, as the main report does; no
number is typed by hand."""

from __future__ import annotations

import datetime
from dataclasses import dataclass
from pathlib import Path

from experiments.matrix import RESULTS, run_parts
from experiments.report.claims import PAPER_TABLE_III
from experiments.report.load import commit, machine, read_json, read_results
from experiments.conditions import (ANYGOAL_CONDITIONS, ANYGOAL_PARTS, BASELINE_CONDITIONS, BUDGETS, CONDITIONS,
                                   MULTIPLIERS, NOISE_MODELS, NOISE_VARIANT, ROBOT_BASELINE_CONDITIONS, SEEDS, TARGET,
                                   TRAINED_UNDER, AnyGoalPart, AnyGoalRun, Condition, trained_under)

TARGET_SUCCESS = 0.95
"""Issue 43's route target: trained with noise, at the gaussian model's multiplier 1, over 200 trials."""
TARGET_TASKS = ("1", "2")
"""The tasks the route target is set for (the real environment's runs are set beside Table III instead)."""


@dataclass(frozen=True)
class Row:
    """One run under every condition it was evaluated in."""

    run: str
    method: str
    trained: str
    """'lattice' or the noise it was trained under."""
    seed: str
    entry: dict
    """Its evaluation row of any condition (frames, minutes, machine: the same in all)."""
    cells: dict[str, dict]
    """Condition name → its evaluation row."""


def load(results: Path, task: str) -> list[Row]:
    """The task's runs, one Row each, in the order the study lists them; [] without results."""
    by_run: dict[str, dict[str, dict]] = {}
    for condition in CONDITIONS:
        data = read_json(Path(results) / f"task{task}-{condition.name}.json")
        for entry in (data or {}).get("runs", {}).values():
            by_run.setdefault(entry["run"], {})[condition.name] = entry
    rows = []
    for run, cells in by_run.items():
        profile, method, seed = run_parts(run)
        rows.append(Row(run, method, trained_under(profile), seed, next(iter(cells.values())), cells))
    return sorted(rows, key=lambda r: (r.trained != "lattice", r.method != "regional", r.seed))


def percent(entry: dict | None) -> str:
    if entry is None:
        return "–"
    return f"{100 * entry['successes'] / entry['trials']:.1f} %"


def cell(entry: dict | None) -> str:
    """'success · SPL (m) · hits a trial' of one evaluation row."""
    if entry is None:
        return "–"
    spl = entry.get("spl_metres", entry["spl"])
    hits = entry.get("avg_collisions")
    return f"{entry['successes']}/{entry['trials']} · {spl:.2f} · {'–' if hits is None else f'{hits:.1f}'}"


def target_lines(task: str, rows: list[Row]) -> list[str]:
    """Issue 43's route target, per noise-trained seed, and the lattice-trained runs under the same noise."""
    out = []
    trained = [r for r in rows if r.trained != "lattice" and TARGET.name in r.cells]
    for row in trained:
        entry = row.cells[TARGET.name]
        rate = entry["successes"] / entry["trials"]
        verdict = (f": {'meets' if rate >= TARGET_SUCCESS else 'misses'} the target of ≥ {100 * TARGET_SUCCESS:.0f} %"
                   if task in TARGET_TASKS else "")
        ratio = (f", {int(row.entry['frames']) / int(BUDGETS[task]):.1f}× the lattice rows' budget"
                 if row.entry.get("frames") and task in BUDGETS else "")
        noise = ("gaussian noise" if row.trained == TRAINED_UNDER[NOISE_VARIANT]
                 else "the " + row.trained.replace(" × ", " model × "))
        out.append(f"- {row.method} trained under {noise} (seed {row.seed}, {frames(row.entry)} frames{ratio}), at "
                   f"{TARGET.name}: {entry['successes']}/{entry['trials']} = {percent(entry)}, SPL (m) "
                   f"{entry['spl_metres']:.2f}{verdict}.")
    for row in (r for r in rows if r.trained == "lattice" and TARGET.name in r.cells):
        entry = row.cells[TARGET.name]
        out.append(f"- {row.method} trained on the lattice (seed {row.seed}) at {TARGET.name}: "
                   f"{entry['successes']}/{entry['trials']} = {percent(entry)}.")
    return out


def zero_noise_lines(results: Path, task: str, rows: list[Row]) -> list[str]:
    """Multiplier 0 beside the lattice: continuous motion without noise visits the lattice's poses, so a run's rate
    there should be its lattice evaluation's (experiments/results/task<N>.json, from the task's start) up to the
    trials drawn."""
    lattice = read_results(Path(results).parent, task)
    if lattice is None:
        return []
    by_run = {e["run"]: e for e in lattice["runs"].values() if isinstance(e, dict) and "run" in e}
    zero = Condition("gaussian", 0.0).name
    pairs = [f"{row.method} seed {row.seed} {percent(row.cells[zero])} against {percent(by_run[row.run])}"
             for row in rows if zero in row.cells and row.run in by_run]
    return [f"- Multiplier 0 against the lattice evaluation (REPORT.md's Table II): {'; '.join(pairs)}."] if pairs else []


def frames(entry: dict) -> str:
    value = entry.get("frames")
    return "–" if value is None else f"{int(value):,}"


def minutes(entry: dict) -> str:
    value = entry.get("train_minutes")
    return "–" if value is None else f"{value:.1f}"


def table_iii_lines(task: str, rows: list[Row]) -> list[str]:
    """The real environment only: the paper's real robot (Table III) beside each run under the robot model at × 1,
    hits and actions counted over the successful trials, as Table III counts them."""
    if task != "real":
        return []
    robot = Condition("robot", 1.0).name
    paper = PAPER_TABLE_III
    said = [f"{r.method} ({r.trained}, seed {r.seed}) {e['successes']}/{e['trials']}, {number(e, 'avg_collisions')} "
            f"hits and {number(e, 'avg_length')} actions a success" for r in rows if (e := r.cells.get(robot)) is not None]
    if not said:
        return []
    return [f"- The paper's real robot (Table III, a P3-DX on 1 m steps and 90° turns): {paper['successes']}/"
            f"{paper['trials']}, {paper['avg_collisions']:.2f} hits and {paper['avg_length']:.2f} actions a success; "
            f"simulated here under the robot model at × 1: {'; '.join(said)}."]


def number(entry: dict, key: str) -> str:
    """``entry[key]`` to two decimals ('–': none, as where no trial succeeded)."""
    value = entry.get(key)
    return "–" if value is None else f"{value:.2f}"


def title(task: str) -> str:
    return "The real environment (the paper's Table III)" if task == "real" else f"Task {task}"


def task_lines(results: Path, task: str, rows: list[Row]) -> list[str]:
    names = [c.name for c in CONDITIONS]
    lines = [f"## {title(task)}", "",
             "Each cell: successes/trials · SPL (m) · hits a trial (blocked or shortened moves), from the task's start.",
             "", "| method | trained | seed | frames | minutes | " + " | ".join(names) + " |",
             "|---|---|---|---|---|" + "---|" * len(names)]
    for row in rows:
        lines.append(f"| {row.method} | {row.trained} | {row.seed} | {frames(row.entry)} | {minutes(row.entry)} | "
                     + " | ".join(cell(row.cells.get(name)) for name in names) + " |")
    machines = sorted({r.entry["machine"]["cpu"] for r in rows if isinstance(r.entry.get("machine"), dict)})
    lines += ["", f"Trained on: {', '.join(machines) or 'not recorded'}.", "",
              *target_lines(task, rows), *zero_noise_lines(results, task, rows), *table_iii_lines(task, rows), ""]
    return lines


def anygoal_lines(results: Path, part: AnyGoalPart) -> list[str]:
    """One task's any-goal part: each run over the fixed episodes under each condition, dead reckoning alone and
    re-localised side by side, and the part's target; [] without results."""
    by_run: dict[str, dict[str, dict]] = {}
    for condition in ANYGOAL_CONDITIONS:
        data = read_json(part.json(results, condition))
        for entry in (data or {}).get("runs", {}).values():
            by_run.setdefault(entry["run"], {})[condition.name] = entry
    if not by_run:
        return []
    noisy = {str(run.path): run for run in part.runs if run.noise}
    lines = [f"## Task {part.task}, any goal: dead reckoning and re-localisation", "",
             "The regional method with `distnav train --goals any` (no decoder, goals in distance and bearing from the "
             "pose the robot believes), over the task's fixed episodes (start and goal anywhere), each noise model at "
             "each multiplier. Each cell: successes/trials · SPL (m) · hits a trial by dead reckoning → the same "
             "navigator *re-localised*, its dead-reckoned pose corrected every step from the run's embedding "
             "database (`--relocalise`). × 0 is continuous motion without noise under either model (dead reckoning "
             "is exact there).", "",
             "| run | trained | seed | frames | minutes | noise | " + " | ".join(f"× {x:g}" for x in MULTIPLIERS) + " |",
             "|---|---|---|---|---|---|" + "---|" * len(MULTIPLIERS)]
    for run, cells in sorted(by_run.items(), key=lambda item: (item[0] in noisy, item[0])):
        entry = next(iter(cells.values()))
        trained = "gaussian × 1" if run in noisy else "lattice"
        _, method, seed = run_parts(run)
        for model in NOISE_MODELS:
            lines.append(f"| {method} | {trained} | {seed} | {frames(entry)} | {minutes(entry)} | {model} | "
                         + " | ".join(reckoned_and_fixed(cells, model, x) for x in MULTIPLIERS) + " |")
    notes = anygoal_target_lines(part, by_run, noisy)
    for run, cells in by_run.items():
        for plain in (c for c in ANYGOAL_CONDITIONS if not c.relocalise and c.multiplier == TARGET.multiplier):
            fixed = Condition(plain.model, plain.multiplier, True)
            if plain.name in cells and fixed.name in cells:
                notes.append(f"{run} at {plain.name}: {percent(cells[plain.name])} by dead reckoning, "
                             f"{percent(cells[fixed.name])} re-localised")
    return lines + ([""] + [f"- {n}." for n in notes] if notes else []) + [""]


def reckoned_and_fixed(cells: dict[str, dict], model: str, multiplier: float) -> str:
    """A run's any-goal cell under ``model`` × ``multiplier``: dead reckoning → re-localised (× 0: no noise, the
    gaussian model's condition under either); '–' where neither was evaluated."""
    model = NOISE_MODELS[0] if multiplier == 0 else model
    plain, fixed = Condition(model, multiplier), Condition(model, multiplier, True)
    if fixed.name not in cells:
        return cell(cells.get(plain.name))
    return f"{cell(cells.get(plain.name))} → {cell(cells[fixed.name])}"


def anygoal_target_lines(part: AnyGoalPart, by_run: dict[str, dict[str, dict]],
                         noisy: dict[str, AnyGoalRun]) -> list[str]:
    """Issue 43's any-goal target (success and SPL (m) at gaussian × 1), by dead reckoning alone and re-localised,
    for each run trained under noise, with its frames against its lattice twin's; [] where the part sets none."""
    if part.target is None:
        return []
    success, spl = part.target
    lattice = [cells[TARGET.name] for run, cells in by_run.items() if run not in noisy and TARGET.name in cells]
    twin = lattice[0].get("frames") if lattice else None
    lines = []
    for condition in (TARGET, Condition(TARGET.model, TARGET.multiplier, True)):
        for run in (r for r in by_run if r in noisy and condition.name in by_run[r]):
            entry = by_run[run][condition.name]
            rate, got = entry["successes"] / entry["trials"], entry.get("spl_metres", entry["spl"])
            ratio = f", {entry['frames'] / twin:.1f}× its lattice twin's frames" if twin and entry.get("frames") else ""
            met = rate >= success and got >= spl
            lines.append(f"{run} at {condition.name}: {percent(entry)}, SPL (m) {got:.2f}{ratio}: "
                         + ("meets" if met else "misses") + f" the target of ≥ {100 * success:.0f} % and SPL (m) ≥ {spl:g}")
    return lines


def write_robustness_report(results: Path = RESULTS / "robustness") -> Path:
    from experiments.report import write_lines

    results = Path(results)
    sections = []
    for task in SEEDS:
        rows = load(results, task)
        if rows:
            sections += task_lines(results, task, rows)
    for part in ANYGOAL_PARTS:
        sections += anygoal_lines(results, part)
    if not sections:
        raise FileNotFoundError(f"{results}: no robustness results to report (run `python -m experiments.robustness`)")
    baseline = ", ".join(c.name for c in BASELINE_CONDITIONS)
    robot_baseline = ", ".join(c.name for c in ROBOT_BASELINE_CONDITIONS)
    lines = ["# distnav: route policies under actuation and odometry noise", "",
             f"Generated by `python -m experiments.robustness` on {datetime.date.today().isoformat()}, commit "
             f"{commit()}.", "", f"Generated on: {machine()}.", "",
             "Every evaluation moves the robot continuously (`--motion continuous`, distnav/world/motion.py): a "
             "forward and a turn are perturbed by the noise model at the multiplier the column names (`gaussian`: "
             "RoboTHOR's σ as fractions of the step and turn; `robot`: the LoCoBot figures habitat-sim ships, with "
             "their systematic drift; docs/environment.md), a move that meets an obstacle stops at contact and "
             "counts a hit, and the image is the cached view nearest the true pose. Multiplier 0 is continuous "
             "motion without noise. The route policies read the goal in the building's frame and no pose, so the "
             "noise reaches them through what they see and where they stand; runs trained under noise were "
             "trained at the noise their \"trained\" column names (gaussian × 1 unless it says otherwise) on the "
             f"frames of their lattice twin. A3C baselines: {baseline} only ({robot_baseline} for an A3C run "
             "trained under the robot model).", "",
             *sections]
    return write_lines(results / "REPORT.md", lines)
