"""Evaluation of whole-route navigation (paper section V-B, Table II): the one function the CLI, the
tests and the reproduction script use, and its report (Markdown table, JSON).

:func:`evaluate` runs every trained run's :class:`~distnav.nav.navigator.Navigator` and the two
reference rows (the shortest-path oracle and a uniformly random policy, :mod:`distnav.nav.policies`)
through the same trials (:mod:`distnav.nav.trials`) and summarises each row with the metrics of
:mod:`distnav.nav.metrics`. :class:`EvaluationSettings` (:mod:`distnav.nav.settings`) holds the settings
and their defaults, which the CLI's options show and the JSON records. :mod:`distnav.nav.figures` draws a
report's trajectories and a GIF of one trial.
"""

from __future__ import annotations

import json
import time
from collections import Counter
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from distnav.config import load_task
from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.nav.bundle import BundlePolicy, bundle_world
from distnav.nav.episodes import DOOR_BUCKETS, door_bucket, read_episodes
from distnav.nav.metrics import TrialResult, summarize
from distnav.nav.navigator import Navigator
from distnav_runtime.rules import TURN
from distnav.nav.policies import OraclePolicy, RandomPolicy
from distnav.nav.protocols import Policy
from distnav.nav.settings import DEFAULTS, EvaluationSettings
from distnav.nav.trials import START_TEXT, make_trial_envs, run_trials
from distnav.runs import RunDir, default_run_dirs, open_run
from distnav.train_config import METHODS
from distnav.world.world import World
from distnav_runtime.bundle import Bundle


@dataclass
class EvaluationRow:
    name: str
    kind: str
    """'run' or 'reference'."""
    summary: dict
    trials: list[TrialResult]
    run_dir: str | None = None
    world: Any = None
    region_names: list[str] | None = None
    """Regions the selected indices refer to (the world's), None without a selector."""
    steps_per_second: float = 0.0
    budget: dict | None = None
    """A run row's training budget as configured and as trained (:attr:`distnav.runs.TrainedRun.budget`)."""
    record: dict | None = None
    """A run row's training: options beyond the defaults, frames, minutes, machine (:attr:`distnav.runs.TrainedRun.record`)."""


@dataclass
class EvaluationReport:
    task: str
    settings: dict
    """:meth:`EvaluationSettings.recorded` of the settings it ran by."""
    rows: list[EvaluationRow]

    def row(self, name: str) -> EvaluationRow:
        for r in self.rows:
            if r.name == name:
                return r
        raise KeyError(name)

    def to_json(self) -> dict:
        def clean(value):
            if isinstance(value, float) and not np.isfinite(value):
                return None
            return value

        def entry(r):
            row = {"run": r.run_dir, **{k: clean(v) for k, v in r.summary.items()},
                   "steps_per_second": round(r.steps_per_second, 1), "failed_in": failed_in(r)}
            jobs = failed_at(r)
            if jobs is not None:
                row["failed_at"] = jobs
            if r.budget is not None:
                row["budget"] = r.budget
            if r.record is not None:
                row.update(r.record)
            return row

        return {
            "task": self.task,
            "settings": self.settings,
            "runs": {r.name: entry(r) for r in self.rows if r.kind == "run"},
            "references": {r.name: entry(r) for r in self.rows if r.kind == "reference"},
        }

    def to_markdown(self) -> str:
        """Table II with our extra columns, one line per run and reference."""
        na = "N/A"

        def fmt(value, spec: str) -> str:
            missing = value is None or (isinstance(value, float) and not np.isfinite(value))
            return na if missing else format(value, spec)

        head = (f"| {self.task} | Success rate | Average hitting times | Average length | SPL | SPL (m) | Soft-SPL | "
                "Soft-SPL (m) | Distance left | Selector accuracy |")
        lines = [head, "|---|---|---|---|---|---|---|---|---|---|"]
        for r in self.rows:
            s = r.summary
            label = r.name if r.kind == "run" else f"*{r.name}*"
            sel = na if s["selector_accuracy"] is None else f"{100 * s['selector_accuracy']:.1f}%"
            lines.append(
                f"| {label} | {s['successes']}/{s['trials']} | {fmt(s['avg_collisions'], '.2f')} | "
                f"{fmt(s['avg_length'], '.2f')} | {fmt(s['spl'], '.3f')} | {fmt(s.get('spl_metres'), '.3f')} | "
                f"{fmt(s.get('soft_spl'), '.3f')} | {fmt(s.get('soft_spl_metres'), '.3f')} | "
                f"{fmt(s['final_distance'], '.1f')} | {sel} |"
            )
        settings = self.settings
        if any("by_doors" in r.summary for r in self.rows):
            lines += ["", "| by doors on the shortest path | " + " | ".join(DOOR_BUCKETS) + " |",
                      "|---|" + "---|" * len(DOOR_BUCKETS)]
            for r in self.rows:
                groups = r.summary.get("by_doors", {})
                cells = [f"{100 * groups[b]['success_rate']:.0f}% ({groups[b]['trials']}), SPL {groups[b]['spl']:.2f}"
                         if b in groups else "–" for b in DOOR_BUCKETS]
                lines.append(f"| {r.name if r.kind == 'run' else '*' + r.name + '*'} | " + " | ".join(cells) + " |")
        lines.append("")
        whence = (f"the episodes of {settings['episodes']}" if settings.get("episodes")
                  else START_TEXT[settings.get("starts", "task")])
        lines.append(
            f"{settings['trials']} trials per row from {whence}, "
            f"at most {settings['max_steps']} actions, "
            f"actions {acting(settings)}, seed {settings['seed']}; hitting times and length over successful trials only; "
            "SPL and Soft-SPL count actions (turns and blocked moves too), SPL (m) and Soft-SPL (m) metres walked "
            "(habitat-lab's); distance left in actions."
        )
        return "\n".join(lines)


def acting(settings: dict) -> str:
    """How a table's actions were chosen, from its recorded settings: 'sampled' (at a temperature other than 1,
    it), or 'greedy'; and the after-hit rule where the evaluation set one."""
    text = "sampled" if settings.get("sample", True) else "greedy"
    if settings.get("sample", True) and settings.get("temperature", 1.0) != 1.0:
        text += f" at temperature {settings['temperature']:g}"
    rule = settings.get("after_hit")
    return text + ("" if rule is None else {"turn": ", no forward after a blocked one",
                                            "any": ", forward allowed after a blocked one"}[rule])


def failed_in(row: EvaluationRow) -> dict[str, int] | None:
    """Where the failed trials of ``row`` stopped: {region of the last pose: trials}, in the task's order."""
    if row.world is None:
        return None
    names = list(row.world.region_names)
    last = [int(row.world.pose_region[t.poses[-1]]) for t in row.trials if not t.success and len(t.poses)]
    counts = np.bincount(np.asarray(last, dtype=np.int64), minlength=len(names))
    return {name: int(n) for name, n in zip(names, counts) if n}


GOAL_JOB = "the goal"
""":func:`failed_at`'s name for the job of a head told the goal itself (the goal's region)."""


def failed_at(row: EvaluationRow) -> dict[str, dict[str, int]] | None:
    """Where the failed trials of an any-goal run stopped and what the plan had the acting head do there:
    {region of the last pose: {"door <id> → <region across it>" or :data:`GOAL_JOB`: trials}}, the regions
    in the task's order, the most frequent job first; None for a policy without a plan (a route-trained run,
    the references). A door that does not touch the last pose's region (the selector's region was another)
    is named with both its regions."""
    if row.world is None or all(t.doors is None for t in row.trials):
        return None
    failed = [(t, t.doors) for t in row.trials if not t.success and t.doors is not None and len(t.doors)]
    names, graph = list(row.world.region_names), row.world.graph
    jobs: dict[int, Counter] = {}
    for t, doors in failed:
        region, door = int(row.world.pose_region[t.poses[-1]]), int(doors[-1])
        if door < 0:
            job = GOAL_JOB
        elif region in graph.doors[door].regions:
            job = f"door {door} → {names[graph.doors[door].other(region)]}"
        else:
            job = f"door {door} ({' ↔ '.join(names[k] for k in graph.doors[door].regions)})"
        jobs.setdefault(region, Counter())[job] += 1
    return {names[k]: dict(jobs[k].most_common()) for k in sorted(jobs)}


def evaluate(
    task: Any,
    runs: Sequence[str | Path] | None = None,
    settings: EvaluationSettings | None = None,
    *,
    references: bool = True,
    backend: str = "auto",
    progress: bool = True,
    echo=None,
    precision: str | None = None,
    bundles: Sequence[str | Path] = (),
    **overrides: Any,
) -> EvaluationReport:
    """Evaluate every run (default: those of :func:`distnav.runs.default_run_dirs` that exist) and the
    reference rows on ``task``, by ``settings`` (default: :data:`distnav.nav.settings.DEFAULTS`) with
    ``overrides`` (its field names: ``trials=20, starts="random"``, ...).

    Each run's navigator acts in a world with the run's own agent and regions; the run must have been
    trained on this task's scene, start and goal. The references use the first run's world (the
    task's own world without runs). ``starts="random"`` starts trial i at a random pose drawn from
    seed + i, the same poses for every run and reference row.
    """
    settings = (settings or DEFAULTS).replace(**overrides)  # checks every value (EvaluationSettings)
    trials, max_steps, seed, starts = settings.trials, settings.max_steps, settings.seed, settings.starts
    task_cfg = load_task(task)
    if runs is None and bundles:
        runs = []
    if runs is None:
        candidates = default_run_dirs(task_cfg.name)
        runs = [r for r in candidates if RunDir(r).is_trained()]
        if not runs:
            raise DistnavError(
                f"no trained run in the default folders ({', '.join(map(str, candidates[:len(METHODS)]))}, ...): "
                f"train with `distnav train --task {task}` (and `--regions none` for the baseline), or pass --run DIR"
            )
    echo = echo or (lambda _: None)
    trained = [open_run(r, task_cfg, precision) for r in runs]
    episodes = None
    if settings.episodes is not None:  # every row plays the file's episodes; each run's world must be theirs
        worlds = [t.world for t in trained] or [World.load(task_cfg)]
        for world in worlds[:-1]:
            read_episodes(settings.episodes, world)  # (checks that they are this world's episodes)
        episodes = read_episodes(settings.episodes, worlds[-1])
        settings = settings.replace(trials=len(episodes))
        trials = settings.trials
    navigators = [Navigator.from_run(t, smooth_k=settings.smooth_k, switch_rule=settings.switch_rule, seed=seed,
                                     sample=settings.sample, relocalise=settings.relocalise,
                                     mask_blocked=None if settings.after_hit is None else settings.after_hit == TURN,
                                     temperature=settings.temperature) for t in trained]
    names = [t.method for t in trained]
    if len(set(names)) < len(names):
        names = [str(t.run_dir) for t in trained]
    size = settings.lockstep
    rows: list[EvaluationRow] = []
    for name, t, nav in zip(names, trained, navigators):
        echo(f"evaluating {name} ({t.run_dir}): {trials} trials")
        row = _evaluate_policy(nav, name, "run", t.world, size, trials, max_steps, seed, backend, progress,
                               str(t.run_dir), starts=starts, episodes=episodes, motion=settings.motion_options())
        row.budget, row.record = t.budget, t.record
        rows.append(row)
    for folder in bundles:  # the robot-side runtime on an exported bundle (its own vote and switch rule)
        bundle = Bundle.load(folder)
        world = bundle_world(bundle, task_cfg)
        echo(f"evaluating the bundle {folder}: {trials} trials")
        rows.append(_evaluate_policy(BundlePolicy(bundle, sample=settings.sample, seed=seed,
                                                  relocalise=settings.relocalise, temperature=settings.temperature,
                                                  after_hit=settings.after_hit), f"bundle {folder}",
                                     "run", world, size, trials, max_steps, seed, backend, progress, str(folder),
                                     starts=starts, episodes=episodes, motion=settings.motion_options()))
    if references:
        world = trained[0].world if trained else World.load(task_cfg)
        envs = make_trial_envs(world, size, max_steps, backend, starts, settings.motion_options())
        for policy in (OraclePolicy(envs), RandomPolicy()):
            rows.append(_evaluate_policy(policy, policy.name, "reference", world, size, trials, max_steps,
                                         seed, backend, progress, envs=envs, episodes=episodes))
    return EvaluationReport(task_cfg.name, settings.recorded(), rows)


def by_doors(results: list[TrialResult], episodes: list[dict]) -> dict[str, dict]:
    """Success, SPL and Soft-SPL of the trials grouped by the doors on their episode's shortest path (0, 1, 2, 3+)."""
    groups: dict[str, list[TrialResult]] = {}
    for result, episode in zip(results, episodes):
        groups.setdefault(door_bucket(episode["num_doors"]), []).append(result)
    keep = ("trials", "successes", "success_rate", "spl", "spl_metres", "soft_spl", "soft_spl_metres", "final_distance",
            "avg_collisions")
    return {bucket: {k: summarize(groups[bucket])[k] for k in keep} for bucket in DOOR_BUCKETS if bucket in groups}


def _evaluate_policy(policy: Policy, name, kind, world, size, trials, max_steps, seed, backend, progress,
                     run_dir=None, envs=None, starts="task", episodes=None, motion=None) -> EvaluationRow:
    envs = envs or make_trial_envs(world, size, max_steps, backend, starts, motion)
    start = time.perf_counter()
    results = run_trials(policy, envs, trials, seed=seed, progress=progress, desc=name, episodes=episodes)
    elapsed = time.perf_counter() - start
    steps = sum(r.actions for r in results)
    summary = summarize(results)
    if episodes is not None:
        summary["by_doors"] = by_doors(results, episodes)
    return EvaluationRow(name, kind, summary, results, run_dir, world,
                         list(world.region_names) if policy.has_selector else None, steps / max(elapsed, 1e-9))


def write_json(report: EvaluationReport, path: Path) -> Path:
    """Write :meth:`EvaluationReport.to_json` to ``path`` (atomically); → the path."""
    text = json.dumps(report.to_json(), indent=2) + "\n"
    atomic_write(Path(path), lambda tmp: tmp.write_text(text), size=len(text.encode()), what="evaluation JSON")
    return Path(path)
