"""Evaluation of whole-route navigation (paper section V-B, Table II): the one function the CLI, the
tests and the reproduction script use, its metrics as pure functions, the report, plot and GIF.

A *trial* starts at the task's start pose (or, with ``starts="random"``, at a pose drawn from the
trial's seed among all that can reach the goal) and ends at the goal (success) or after ``max_steps``
actions; the policy samples its actions. Over the trials of one policy (:func:`summarize`):

* success — successes / trials;
* average hitting times and average length — mean collisions and mean actions over the
  *successful* trials only, as the paper defines them (None when no trial succeeded);
* SPL (Anderson et al. 2018) — mean over all trials of S_i · l_i / max(p_i, l_i), with l_i the
  shortest path length and p_i the actions taken;
* final distance — mean geodesic distance (actions) from the last pose to the goal;
* selector accuracy — over every step of every trial, how often the region whose head acted was
  the true region of the pose (None for a policy without a selector).

Trials run in lockstep batches (one env per trial, one batched forward per step; the same seed and
batch size give the same trials); a policy is any
object with ``reset(batch, seed)`` and ``act_batch(images, goals, rows, last_actions) -> actions``, such as the
:class:`~distnav.nav.navigator.Navigator` and the two reference rows here: the shortest-path
oracle and a uniformly random policy.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from distnav.errors import DistnavError
from distnav.nav import STARTS
from distnav.world.scene import atomic_write

JSON_KEYS = ("success_rate", "successes", "trials", "avg_collisions", "avg_length", "spl", "final_distance",
             "selector_accuracy")


# --------------------------------------------------------------------------------------------
# Metrics (pure functions)
# --------------------------------------------------------------------------------------------
@dataclass
class TrialResult:
    """One trial: outcome, counts and the poses it visited."""

    success: bool
    actions: int
    """Actions taken (p_i)."""
    collisions: int
    """Blocked forward moves ("hitting times")."""
    shortest: int
    """Fewest actions from the start to the goal (l_i)."""
    final_distance: int
    """Fewest actions from the last pose to the goal (0 on success)."""
    poses: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(actions + 1,) pose indices visited, the start first."""
    selected: np.ndarray | None = None
    """(actions,) world region index whose head chose each action; None without a selector."""
    true_regions: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(actions,) world region index of the pose each action was chosen at."""


def spl(success: Sequence[bool], shortest: Sequence[float], taken: Sequence[float]) -> float:
    """Success weighted by path length: mean of S_i · l_i / max(p_i, l_i) (1.0 for a perfect agent)."""
    s = np.asarray(success, dtype=np.float64)
    l = np.asarray(shortest, dtype=np.float64)  # noqa: E741
    p = np.asarray(taken, dtype=np.float64)
    if len(s) == 0:
        return float("nan")
    ratio = np.divide(l, np.maximum(p, l), out=np.ones_like(l), where=np.maximum(p, l) > 0)
    return float(np.mean(s * ratio))


def mean_over_successes(values: Sequence[float], success: Sequence[bool]) -> float | None:
    """Mean of ``values`` over the successful trials; None when there is none (printed N/A)."""
    v, s = np.asarray(values, dtype=np.float64), np.asarray(success, dtype=bool)
    return float(v[s].mean()) if s.any() else None


def selector_accuracy(trials: Sequence[TrialResult]) -> float | None:
    """Fraction of steps, over all trials, whose acting region was the true region of the pose."""
    steps = [t for t in trials if t.selected is not None]
    if not steps:
        return None
    hits = sum(int((t.selected == t.true_regions).sum()) for t in steps)
    total = sum(len(t.selected) for t in steps)
    return hits / total if total else None


def summarize(trials: Sequence[TrialResult]) -> dict[str, Any]:
    """Table II's numbers and ours for one policy's trials (keys: :data:`JSON_KEYS`)."""
    success = [t.success for t in trials]
    n, wins = len(trials), int(sum(success))
    return {
        "trials": n,
        "successes": wins,
        "success_rate": wins / n if n else float("nan"),
        "avg_collisions": mean_over_successes([t.collisions for t in trials], success),
        "avg_length": mean_over_successes([t.actions for t in trials], success),
        "spl": spl(success, [t.shortest for t in trials], [t.actions for t in trials]),
        "final_distance": float(np.mean([t.final_distance for t in trials])) if n else float("nan"),
        "selector_accuracy": selector_accuracy(trials),
    }


# --------------------------------------------------------------------------------------------
# Policies for the reference rows (and scripted tests)
# --------------------------------------------------------------------------------------------
class OraclePolicy:
    """The shortest-path oracle: each env's next action along a shortest path (the env's own oracle)."""

    name = "shortest-path oracle"
    selector = None

    def __init__(self, envs: list):
        self.envs = envs

    def reset(self, batch: int, seed: int | None = None) -> None:
        pass

    def act_batch(self, images, goals, rows, last_actions=None) -> np.ndarray:
        return np.array([self.envs[i].unwrapped.oracle_action() for i in rows], dtype=np.int64)


class RandomPolicy:
    """Uniformly random actions from a seeded generator."""

    name = "uniform random"
    selector = None

    def __init__(self, num_actions: int = 3):
        self.num_actions = num_actions
        self.rng = np.random.default_rng(0)

    def reset(self, batch: int, seed: int | None = None) -> None:
        self.rng = np.random.default_rng(seed)

    def act_batch(self, images, goals, rows, last_actions=None) -> np.ndarray:
        return self.rng.integers(0, self.num_actions, size=len(rows))


class ConstantPolicy:
    """The same action every step (always-forward walks into the first wall)."""

    selector = None

    def __init__(self, action: int):
        self.action = int(action)
        self.name = f"always {('forward', 'left', 'right')[self.action]}"

    def reset(self, batch: int, seed: int | None = None) -> None:
        pass

    def act_batch(self, images, goals, rows, last_actions=None) -> np.ndarray:
        return np.full(len(rows), self.action, dtype=np.int64)


# --------------------------------------------------------------------------------------------
# The trial loop
# --------------------------------------------------------------------------------------------
START_TEXT = {"task": "the task's start", "random": "random starts (the same for every row)"}


def make_trial_envs(world, count: int, max_steps: int, backend: str = "auto", starts: str = "task") -> list:
    """``count`` envs of ``world`` starting at the task's start (``starts="random"``: at a pose drawn
    uniformly from those that can reach the goal, from the trial's seed), truncated after ``max_steps``."""
    from distnav.env import NavEnv

    world.ensure_cache(backend, progress=True)
    return [NavEnv(world.task, world=world, backend=backend, max_episode_steps=max_steps, start=starts)
            for _ in range(count)]


def _region_map(policy, world) -> np.ndarray | None:
    """Selector class index → world region index, or None for a policy without a selector."""
    if getattr(policy, "selector", None) is None:
        return None
    names = list(policy.region_names)
    unknown = [n for n in names if n not in world.region_names]
    if unknown:
        raise DistnavError(f"the selector's regions {unknown} are not regions of task '{world.task.name}'")
    return np.array([world.region_names.index(n) for n in names], dtype=np.int64)


def run_trials(
    policy, envs: list, trials: int, seed: int = 0, progress: bool = True, desc: str = ""
) -> list[TrialResult]:
    """Run ``trials`` trials of ``policy`` in lockstep batches of ``len(envs)``.

    Each batch reseeds the policy with ``seed`` + the index of its first trial, so the same seed and
    batch size give the same trials.
    """
    from tqdm import tqdm

    world = envs[0].unwrapped.world
    region_map = _region_map(policy, world)
    pose_region = world.pose_region
    results: list[TrialResult] = []
    # The bar counts the step budget (trials × max steps); a trial ending early adds its unused steps.
    max_steps = envs[0].unwrapped.max_episode_steps
    bar = tqdm(total=trials * max_steps, desc=desc or getattr(policy, "name", "trials"), unit="step",
               disable=not progress, leave=False, unit_scale=True)
    finished, successes = 0, 0
    try:
        for first in range(0, trials, len(envs)):
            n = min(len(envs), trials - first)
            policy.reset(n, seed + first)
            obs, poses, selected, shortest = [], [], [], np.zeros(n, np.int64)
            for i in range(n):
                o, info = envs[i].reset(seed=seed + first + i)
                obs.append(o)
                poses.append([info["pose_index"]])
                selected.append([])
                shortest[i] = info["geodesic_distance"]
            batch_results: list[TrialResult | None] = [None] * n
            active = np.ones(n, dtype=bool)
            while active.any():
                rows = np.flatnonzero(active)
                images = np.stack([obs[i]["image"] for i in rows])
                goals = np.stack([obs[i]["goal"] for i in rows])
                last_actions = np.stack([obs[i]["last_action"] for i in rows])
                actions = np.asarray(policy.act_batch(images, goals, rows, last_actions=last_actions))
                chosen = None if region_map is None else region_map[np.asarray(policy.selected)[rows]]
                for k, i in enumerate(rows):
                    if chosen is not None:
                        selected[i].append(chosen[k])
                    obs[i], _, terminated, truncated, info = envs[i].step(int(actions[k]))
                    poses[i].append(info["pose_index"])
                    if terminated or truncated:
                        active[i] = False
                        batch_results[i] = _trial_result(info, poses[i], int(shortest[i]),
                                                         None if chosen is None else selected[i], pose_region)
                        bar.update(max_steps - batch_results[i].actions)
                        finished += 1
                        successes += int(batch_results[i].success)
                bar.update(len(rows))
                bar.set_postfix_str(f"{finished}/{trials} trials, {successes} successes", refresh=False)
            results.extend(batch_results)
    finally:
        bar.close()
    return results


def _trial_result(info: dict, poses: list[int], shortest: int, selected: list[int] | None,
                  pose_region: np.ndarray) -> TrialResult:
    """The record of a trial that just ended with the env's ``info``."""
    visited = np.asarray(poses, dtype=np.int64)
    return TrialResult(
        success=bool(info["is_success"]),
        actions=len(visited) - 1,
        collisions=int(info["collisions"]),
        shortest=shortest,
        final_distance=int(info["geodesic_distance"]),
        poses=visited,
        selected=None if selected is None else np.asarray(selected, dtype=np.int64),
        true_regions=pose_region[visited[:-1]].astype(np.int64),
    )


# --------------------------------------------------------------------------------------------
# The evaluation: every run side by side with the reference rows
# --------------------------------------------------------------------------------------------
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


@dataclass
class EvaluationReport:
    task: str
    settings: dict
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
            return {"run": r.run_dir, **{k: clean(v) for k, v in r.summary.items()},
                    "steps_per_second": round(r.steps_per_second, 1)}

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

        head = (f"| {self.task} | Success rate | Average hitting times | Average length | SPL | "
                "Distance left | Selector accuracy |")
        lines = [head, "|---|---|---|---|---|---|---|"]
        for r in self.rows:
            s = r.summary
            label = r.name if r.kind == "run" else f"*{r.name}*"
            sel = na if s["selector_accuracy"] is None else f"{100 * s['selector_accuracy']:.1f}%"
            lines.append(
                f"| {label} | {s['successes']}/{s['trials']} | {fmt(s['avg_collisions'], '.2f')} | "
                f"{fmt(s['avg_length'], '.2f')} | {fmt(s['spl'], '.3f')} | {fmt(s['final_distance'], '.1f')} | {sel} |"
            )
        settings = self.settings
        lines.append("")
        lines.append(
            f"{settings['trials']} trials per row from {START_TEXT[settings.get('starts', 'task')]}, "
            f"at most {settings['max_steps']} actions, "
            f"actions sampled, seed {settings['seed']}; hitting times and length over successful trials only; "
            "distance left in actions."
        )
        return "\n".join(lines)


def default_run_dirs(task: Any) -> list[Path]:
    """Where `distnav train --task T` writes by default, for both methods: runs/<task>/regional, runs/<task>/a3c."""
    from distnav.config import load_task

    name = load_task(task).name
    return [Path("runs") / name / "regional", Path("runs") / name / "a3c"]


def evaluate(
    task: Any,
    runs: Sequence[str | Path] | None = None,
    *,
    trials: int = 100,
    max_steps: int = 1000,
    seed: int = 0,
    smooth_k: int | None = None,
    switch_rule: str = "reset",
    references: bool = True,
    batch: int = 100,
    backend: str = "auto",
    progress: bool = True,
    echo=None,
    starts: str = "task",
) -> EvaluationReport:
    """Evaluate every run (default: :func:`default_run_dirs`) and the reference rows on ``task``.

    Each run's navigator acts in a world with the run's own agent and regions; the run must have been
    trained on this task's scene, start and goal. The references use the first run's world (the
    task's own world without runs). ``starts="random"`` starts trial i at a random pose drawn from
    seed + i, the same poses for every run and reference row.
    """
    from distnav.config import load_task
    from distnav.nav import SMOOTH_K
    from distnav.nav.navigator import Navigator, open_run
    from distnav.world.world import World

    if starts not in STARTS:
        raise DistnavError(f"starts: {starts!r} is not one of {', '.join(map(repr, STARTS))}")
    if trials < 1 or max_steps < 1 or batch < 1:
        raise DistnavError(f"trials, max-steps and batch must be at least 1 (got {trials}, {max_steps}, {batch})")
    task_cfg = load_task(task)
    if runs is None:
        runs = default_run_dirs(task_cfg)
        missing = [str(r) for r in runs if not Path(r).is_dir()]
        if missing:
            raise DistnavError(
                f"no run directory at {', '.join(missing)}: train with `distnav train --task {task}` "
                "(and `--regions none` for the baseline), or pass --run DIR"
            )
    echo = echo or (lambda _: None)
    smooth_k = SMOOTH_K if smooth_k is None else smooth_k
    trained = [open_run(r, task_cfg) for r in runs]
    navigators = [Navigator.from_run(t, smooth_k=smooth_k, switch_rule=switch_rule, seed=seed) for t in trained]
    names = [t.method for t in trained]
    if len(set(names)) < len(names):
        names = [str(t.run_dir) for t in trained]
    size = min(batch, trials)
    rows: list[EvaluationRow] = []
    for name, t, nav in zip(names, trained, navigators):
        echo(f"evaluating {name} ({t.run_dir}): {trials} trials")
        rows.append(_evaluate_policy(nav, name, "run", t.world, size, trials, max_steps, seed, backend, progress,
                                     str(t.run_dir), starts=starts))
    if references:
        world = trained[0].world if trained else World.load(task_cfg)
        envs = make_trial_envs(world, size, max_steps, backend, starts)
        for policy in (OraclePolicy(envs), RandomPolicy()):
            rows.append(_evaluate_policy(policy, policy.name, "reference", world, size, trials, max_steps,
                                                    seed, backend, progress, envs=envs))
    settings = {"trials": trials, "max_steps": max_steps, "seed": seed, "batch": size, "smooth_k": smooth_k,
                "switch_rule": switch_rule, "sample": True, "starts": starts}
    return EvaluationReport(task_cfg.name, settings, rows)


def _evaluate_policy(policy, name, kind, world, size, trials, max_steps, seed, backend, progress, run_dir=None,
                     envs=None, starts="task") -> EvaluationRow:
    envs = envs or make_trial_envs(world, size, max_steps, backend, starts)
    start = time.perf_counter()
    results = run_trials(policy, envs, trials, seed=seed, progress=progress, desc=name)
    elapsed = time.perf_counter() - start
    steps = sum(r.actions for r in results)
    has_selector = getattr(policy, "selector", None) is not None
    return EvaluationRow(name, kind, summarize(results), results, run_dir, world,
                         list(world.region_names) if has_selector else None, steps / max(elapsed, 1e-9))


def write_json(report: EvaluationReport, path: Path) -> Path:
    text = json.dumps(report.to_json(), indent=2)
    atomic_write(Path(path), lambda tmp: tmp.write_text(text + "\n"))
    return Path(path)


# --------------------------------------------------------------------------------------------
# Pictures
# --------------------------------------------------------------------------------------------
UNSELECTED_COLOUR = "#333333"


def save_plot(report: EvaluationReport, path: Path, max_trials: int = 20) -> Path:
    """Trajectories of every run (first ``max_trials`` trials) on the top-down map, one panel per run,
    each point coloured by the region whose head acted there (one colour for a run without selector)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from distnav.world.topdown import REGION_COLOURS, draw_map

    rows = [r for r in report.rows if r.kind == "run"] or [r for r in report.rows if r.name == OraclePolicy.name]
    if not rows:
        raise DistnavError("nothing to plot: the evaluation has no run")
    world = rows[0].world
    span = np.ptp(world.grid.positions, axis=0) + 2.0
    width = 7.0
    height = max(2.5, width * span[1] / max(span[0], 1e-6)) + 0.8
    fig, axes = plt.subplots(len(rows), 1, figsize=(width + 3, height * len(rows)), squeeze=False)
    for ax, row in zip(axes[:, 0], rows):
        draw_map(row.world, ax, route=True)
        rng = np.random.default_rng(0)
        for trial in row.trials[:max_trials]:
            # Trials share lattice points: a small offset per trial keeps their paths apart.
            xy = row.world.poses_xyt[trial.poses][:, :2] + rng.uniform(-0.25, 0.25, 2) * row.world.grid.step
            ax.plot(xy[:, 0], xy[:, 1], lw=0.6, alpha=0.5, color="black", zorder=3)
            if trial.selected is None:
                colours = UNSELECTED_COLOUR
            else:
                colours = [REGION_COLOURS[k % len(REGION_COLOURS)] for k in trial.selected]
            ax.scatter(xy[:-1, 0], xy[:-1, 1], c=colours, s=9, zorder=4, edgecolors="white", linewidths=0.3)
        s = row.summary
        ax.set_title(f"{row.name}: {s['successes']}/{s['trials']} successes "
                     f"(first {min(max_trials, len(row.trials))} trials; dots coloured by the selected region)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    fig.tight_layout()
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    plt.close(fig)
    return Path(path)


def save_gif(report: EvaluationReport, path: Path, row_name: str | None = None, max_frames: int = 300,
             backend: str = "auto") -> Path:
    """One trial of a run (its first successful one, else its first) as first-person frames with the map
    beside them: the path so far, the agent, and the region acting. At most ``max_frames`` frames."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image, ImageDraw

    from distnav.world.topdown import REGION_COLOURS, draw_map

    runs = [r for r in report.rows if r.kind == "run"]
    row = report.row(row_name) if row_name else (runs[0] if runs else report.rows[0])
    trial = next((t for t in row.trials if t.success), row.trials[0])
    world = row.world
    cache = world.open_cache(backend)

    # The map once, as pixels, with its data → pixel transform for drawing the agent on each frame.
    span = np.ptp(world.grid.positions, axis=0) + 1.0
    fig, ax = plt.subplots(figsize=(5.0, 5.0 * max(0.5, min(2.0, span[1] / max(span[0], 1e-6)))), dpi=90)
    draw_map(world, ax, route=False)
    ax.set_title(f"{row.name}: trial {row.trials.index(trial)} ({'success' if trial.success else 'failure'})",
                 fontsize=9)
    fig.tight_layout()
    fig.canvas.draw()
    background = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
    xy_px = ax.transData.transform(world.poses_xyt[trial.poses][:, :2])
    xy_px[:, 1] = background.shape[0] - xy_px[:, 1]  # matplotlib counts pixels up, PIL down
    plt.close(fig)

    poses = trial.poses
    keep = np.unique(np.linspace(0, len(poses) - 1, min(max_frames, len(poses))).round().astype(int))
    size = max(256, background.shape[0])
    height = max(size, background.shape[0])
    frames = []
    for k in keep:
        view = Image.fromarray(np.array(cache.images[poses[k]])).resize((size, size), Image.NEAREST)
        panel = Image.fromarray(background)
        draw = ImageDraw.Draw(panel)
        if k > 0:
            draw.line([tuple(p) for p in xy_px[: k + 1]], fill=(0, 0, 0), width=2)
        theta = world.poses_xyt[poses[k], 2]
        px, py = xy_px[k]
        colour = "#000000"
        label = ""
        if trial.selected is not None and k < len(trial.selected):
            colour = REGION_COLOURS[trial.selected[k] % len(REGION_COLOURS)]
            label = f"  selected: {world.region_names[trial.selected[k]]}"
        draw.ellipse([px - 6, py - 6, px + 6, py + 6], fill=colour, outline=(0, 0, 0))
        draw.line([px, py, px + 14 * np.cos(theta), py - 14 * np.sin(theta)], fill=(0, 0, 0), width=2)
        frame = Image.new("RGB", (size + panel.width, height), (255, 255, 255))
        frame.paste(view, (0, 0))
        frame.paste(panel, (size, 0))
        ImageDraw.Draw(frame).text((4, 4), f"step {k}/{len(poses) - 1}{label}", fill=(255, 255, 255))
        frames.append(frame)

    def write(tmp: Path) -> None:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=120, loop=0)

    atomic_write(Path(path), write)
    return Path(path)
