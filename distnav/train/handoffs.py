"""Handoffs: what a route needs of each head, measured while the run trains, and the checkpoint kept for it.

A whole route is only as good as its weakest door. A head's rolling success (the progress line's) is over all of
its training starts, most of them random poses in its region; a route only ever hands it the robot where the
route enters the region, and asks it to leave by one exit. A *handoff* is that job:

* a route run (``goals: task``): each region head from the poses where the task's route enters its region (the
  task's start, or one forward move past the previous region's exit) to its exit; the A3C baseline from the
  task's start to the goal (its handoff is the whole route);
* an any-goal run: each region head from each of its doors (one forward move inside it) to each of its other
  doors, and to cells inside it (unless the run's ``inside_share`` is 0: it never trains them); a region with one
  door also from random poses inside it to that door; the A3C
  baseline from random poses to random cells.

:class:`HandoffValidator` plays ``episodes`` region episodes of every handoff (the starts and goals drawn once,
so each validation asks the same), every head's episodes batched, actions sampled from a seeded generator, in
the run's own region envs (its leaving rule and region target), each within :data:`HANDOFF_SLACK` times its
shortest path: the rate is a function of the weights alone.

:class:`HandoffWatch` is the trainer's piece: it validates a snapshot of the shared weights every
``validate_every`` frames and once more at the end, writes ``RUN/handoffs.csv``, keeps the best-scoring snapshot
as ``RUN/best.pt`` (score: the weakest handoff, then their mean; a tie goes to the later one), publishes each
head's weakest handoff for rebalancing, and with ``stop_handoffs`` ends the run once every handoff reached it in
``stop_window`` validations in a row.
"""

from __future__ import annotations

import csv
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F

from distnav.config import NO_REGIONS
from distnav.env import NavEnv
from distnav.io import write_failures_reported
from distnav.model import RegionModels
from distnav.runs import RunDir, load_checkpoint
from distnav.train.rollout import mask_after_hit
from distnav.train_config import TrainConfig

HANDOFF_FIELDS = ["frames", "elapsed_s", "head", "handoff", "successes", "episodes"]
"""Columns of RUN/handoffs.csv: one row per handoff per validation."""


@dataclass(frozen=True)
class HandoffJob:
    """``len(starts)`` episodes of one handoff: head ``head`` from pose ``starts[i]`` to ``goals[i]``."""

    head: str
    label: str
    """'<where it enters> → <where it leaves>', region names (or start, goal, inside, anywhere)."""
    region: str | None
    """The region the episodes play in (None: the whole task, the A3C baseline)."""
    starts: np.ndarray
    """(n,) int64 pose indices."""
    goals: list[Any]
    """n targets: None (the region env's route target), a door's Target, or an (x, y) cell position in metres."""

    @property
    def key(self) -> str:
        return f"{self.head}: {self.label}"


def _cell_xy(world, cell: int) -> tuple[float, float]:
    x, y = world.grid.positions[cell]
    return float(x), float(y)


ANY_GOAL_SHARE = 4
"""An any-goal head has a handoff per pair of its doors (Task 3: 74 in all): each gets 1/this of ``episodes``."""


def handoff_jobs(world, cfg: TrainConfig, heads: list[str], episodes: int, seed: int = 0) -> list[HandoffJob]:
    """Every handoff of a run's heads (see the module docstring), ``episodes`` each (an any-goal run's:
    ``episodes`` / :data:`ANY_GOAL_SHARE`, at least 1), drawn from ``seed``. An any-goal handoff is labelled
    '<from> → <to> (door <id>)', the door it leaves by."""
    rng = np.random.default_rng(seed)
    if cfg.goals != "task":
        episodes = max(1, -(-episodes // ANY_GOAL_SHARE))
    past_exit = cfg.region_target == "past-exit"
    names = world.region_names

    def draw(poses: np.ndarray) -> np.ndarray:
        return rng.choice(poses, size=episodes, replace=True).astype(np.int64)

    if cfg.regions == NO_REGIONS:
        head = heads[0]
        if cfg.goals == "task":
            return [HandoffJob(head, "start → goal", None, np.full(episodes, world.start_pose), [None] * episodes)]
        cells = np.flatnonzero(np.isin(world.cell_region, world.play_regions))
        poses = np.flatnonzero(np.isin(world.pose_region, world.play_regions))
        goals = [_cell_xy(world, int(c)) for c in rng.choice(cells, size=episodes)]
        return [HandoffJob(head, "anywhere → anywhere", None, draw(poses), goals)]
    jobs = []
    for head in heads:
        k = world.region_index(head)
        if cfg.goals == "task":
            entries = world.entry_poses(head)
            entries = entries[world.distances(head, past_exit)[entries] > 0]
            sources = (["start"] if world.pose_region[world.start_pose] == k else []) + [
                names[j] for j, nxt in enumerate(world.next_region) if nxt == k]
            nxt = world.next_region[k]
            label = f"{'/'.join(sources)} → {names[nxt] if nxt >= 0 else 'goal'}"
            if len(entries):
                jobs.append(HandoffJob(head, label, head, draw(entries), [None] * episodes))
            continue
        graph = world.graph
        doors = list(graph.regions[k].doors)
        env = NavEnv(world.task, region=head, world=world, cache=False, **cfg.env_options())  # for its door targets
        inside = np.flatnonzero(world.cell_region == k)
        region_poses = world.region_poses(k)
        for exit_door in doors:
            door = graph.doors[exit_door]
            reach = world.door_distances(door, k, past_exit)
            target = env.door_target(exit_door)
            for entry in [d for d in doors if d != exit_door] or [None]:
                starts = region_poses if entry is None else world.door_entry_poses(k, entry)
                starts = starts[reach[starts] > 0]
                source = "inside" if entry is None else names[graph.doors[entry].other(k)]
                if len(starts):
                    jobs.append(HandoffJob(head, f"{source} → {names[door.other(k)]} (door {exit_door})", head,
                                           draw(starts), [target] * episodes))
        for entry in doors if cfg.inside_share > 0 else []:  # a run with inside_share 0 never trains them
            starts = world.door_entry_poses(k, entry)
            if len(starts) and len(inside):
                cells = rng.choice(inside, size=episodes)
                jobs.append(HandoffJob(head, f"{names[graph.doors[entry].other(k)]} → inside", head, draw(starts),
                                       [_cell_xy(world, int(c)) for c in cells]))
        env.close()
    return jobs


class HandoffValidator:
    """Plays every handoff's episodes with given weights → each handoff's success rate (see the module docstring)."""

    def __init__(self, world, cfg: TrainConfig, heads: list[str], episodes: int, seed: int = 0,
                 backend: str = "auto"):
        self.world, self.cfg, self.seed = world, cfg, seed
        self.jobs = handoff_jobs(world, cfg, heads, episodes, seed)
        options = cfg.env_options()
        episodes_of: dict[str, int] = {}
        region_of: dict[str, str | None] = {}
        for job in self.jobs:
            episodes_of[job.head] = episodes_of.get(job.head, 0) + len(job.starts)
            region_of[job.head] = job.region
        self.envs: dict[str, list[NavEnv]] = {  # one env per episode of a head's handoffs, played in lockstep
            head: [NavEnv(world.task, region=region_of[head], world=world, backend=backend, cache=True, **options)
                   for _ in range(count)]
            for head, count in episodes_of.items()}

    @torch.no_grad()
    def run(self, models: RegionModels) -> dict[str, tuple[int, int]]:
        """{handoff key: (successes, episodes)} of ``models`` (every handoff, in :attr:`jobs` order), on one thread:
        the trainer validates while its workers train, and two threads on the two cores they use took 4× as
        long (Task 2's start → goal, 16 episodes: 24 s against 6 s, measured side by side) and slowed them."""
        generator = torch.Generator().manual_seed(self.seed)
        out: dict[str, tuple[int, int]] = {}
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            for head, envs in self.envs.items():
                jobs = [j for j in self.jobs if j.head == head]
                plays = [(j.key, int(s), g) for j in jobs for s, g in zip(j.starts, j.goals)]
                wins = _play(models, head, envs[: len(plays)], plays, generator,
                             mask_blocked=self.cfg.mask_blocked)
                for job in jobs:
                    won = [w for (key, _, _), w in zip(plays, wins) if key == job.key]
                    out[job.key] = (int(sum(won)), len(won))
        finally:
            torch.set_num_threads(threads)
        return out

    def close(self) -> None:
        for envs in self.envs.values():
            for env in envs:
                env.close()


def _play(models: RegionModels, head: str, envs: list[NavEnv], plays: list[tuple[str, int, Any]],
          generator: torch.Generator, mask_blocked: bool = False) -> list[bool]:
    """Play one episode per env, all in lockstep (one batched forward a step) → whether each succeeded
    (``mask_blocked``: as the run trains, no forward right after one that moved nowhere)."""
    observations, poses, limit = [], [], []
    for env, (_, start, goal) in zip(envs, plays):
        options: dict[str, Any] = {"pose": start}
        if goal is not None:
            options["goal"] = goal
        obs, info = env.reset(options=options)
        observations.append(obs)
        poses.append(info["pose_estimate"])
        limit.append(handoff_steps(env.max_episode_steps, info["geodesic_distance"]))
    n = len(envs)
    hidden = models.initial_hidden(n)
    active = np.ones(n, dtype=bool)
    success = np.zeros(n, dtype=bool)
    steps = 0
    while active.any():
        rows = np.flatnonzero(active)
        stack = lambda key: np.stack([observations[i][key] for i in rows])  # noqa: E731
        embedding = models.embed(stack("image"))
        logits, _, (h, c) = models.act(head, embedding, stack("goal"), (hidden[0][rows], hidden[1][rows]),
                                       stack("last_action"), np.asarray([poses[i] for i in rows], np.float32))
        hidden[0][rows], hidden[1][rows] = h, c
        if mask_blocked:
            logits, _ = mask_after_hit(logits, stack("last_action"), np.full(len(rows), steps > 0))
        actions = torch.multinomial(F.softmax(logits, -1), 1, generator=generator)[:, 0].tolist()
        for i, action in zip(rows, actions):
            observations[i], _, terminated, truncated, info = envs[i].step(action)
            poses[i] = info["pose_estimate"]
            if terminated or truncated or steps + 1 >= limit[i]:
                active[i] = False
                success[i] = bool(info["is_success"])
        steps += 1
    return success.tolist()


HANDOFF_SLACK = 5
"""A handoff episode counts as a success only within this many times its shortest path's actions (and at least
:data:`HANDOFF_MIN_STEPS`): a head that needs more has not learnt the door, and the cap bounds a validation's cost."""
HANDOFF_MIN_STEPS = 50


def handoff_steps(max_episode_steps: int, shortest: int) -> int:
    """The step limit of a handoff episode whose shortest path takes ``shortest`` actions."""
    return min(max_episode_steps, max(HANDOFF_MIN_STEPS, HANDOFF_SLACK * int(shortest)))


def score(rates: dict[str, tuple[int, int]]) -> tuple[float, float]:
    """(the weakest handoff's success rate, the mean rate): what :class:`HandoffWatch` keeps the best of."""
    values = [s / n for s, n in rates.values() if n]
    return (min(values), float(np.mean(values))) if values else (0.0, 0.0)


def weakest_by_head(rates: dict[str, tuple[int, int]], heads: list[str]) -> list[float]:
    """Each head's weakest handoff rate (−1: a head without handoffs)."""
    out = []
    for head in heads:
        values = [s / n for key, (s, n) in rates.items() if key.split(": ", 1)[0] == head and n]
        out.append(min(values) if values else -1.0)
    return out


class HandoffWatch:
    """The trainer's handoff validation (see the module docstring). ``snapshot()`` → a copy of the shared weights
    and the counters then; ``save(path, models, counters)`` writes a checkpoint of them; ``publish(rates)`` hands
    each head's weakest handoff to the workers (rebalancing); ``echo`` prints a line."""

    def __init__(self, run_dir: Path, cfg: TrainConfig, world, heads: list[str], frames: int,
                 snapshot: Callable[[], tuple[RegionModels, dict]], save: Callable[[Path, RegionModels, dict], None],
                 publish: Callable[[list[float]], None], echo: Callable[[str], None], enabled: bool = True):
        self.cfg, self.heads, self.snapshot, self.save, self.publish, self.echo = cfg, heads, snapshot, save, publish, echo
        self.enabled = enabled and cfg.handoff_episodes > 0
        self.run = RunDir(run_dir)
        self.next_at = (frames // cfg.validate_every + 1) * cfg.validate_every
        self.best: tuple[float, float] | None = None
        self.best_frames: int | None = None
        self.last: dict[str, tuple[int, int]] = {}
        self.streak = 0
        self.stopped: str | None = None
        """Why the handoffs ended the run (``stop_handoffs`` reached), or None."""
        self.seconds = 0.0
        """Seconds spent validating in this session."""
        if not self.enabled:
            return
        self.validator = HandoffValidator(world, cfg, heads, cfg.handoff_episodes, seed=cfg.seed, backend=cfg.backend)
        kept = self.run.best
        if kept.is_file():  # a resumed run: the best so far is the one to beat
            counters = load_checkpoint(kept).counters
            if "handoff_score" in counters:
                self.best = tuple(counters["handoff_score"])
                self.best_frames = int(counters["frames"])

    def tick(self, frames: int, elapsed: float) -> bool:
        """Validate when due; → True when the run should stop (every handoff learnt, ``stop_handoffs``)."""
        if not self.enabled or frames < self.next_at or self.stopped:
            return False
        self.next_at = (frames // self.cfg.validate_every + 1) * self.cfg.validate_every
        self.validate(elapsed)
        return self.stopped is not None

    def validate(self, elapsed: float, final: bool = False) -> None:
        """Validate the current weights, log them, keep them when best, and update the stop rule."""
        if not self.enabled:
            return
        started = time.perf_counter()
        models, counters = self.snapshot()
        rates = self.validator.run(models)
        self.seconds += time.perf_counter() - started
        self.last = rates
        self._log(int(counters["frames"]), elapsed, rates)
        self.publish(weakest_by_head(rates, self.heads))
        now = score(rates)
        kept = self.best is None or now >= self.best
        if kept:
            self.best, self.best_frames = now, int(counters["frames"])
            self.save(self.run.best, models, {**counters, "handoff_score": list(now)})
        heads = " · ".join(f"{head} {rate:.0%}" for head, rate in self.weakest().items())
        self.echo(f"handoffs at {int(counters['frames']):,} frames{' (final)' if final else ''}, weakest per head: "
                  f"{heads}{'; kept as ' + self.run.best.name if kept else ''}")
        threshold = self.cfg.stop_handoffs
        if threshold is not None and not final:
            self.streak = self.streak + 1 if now[0] >= threshold else 0
            if self.streak >= self.cfg.stop_window:
                self.stopped = (f"every handoff ≥ {threshold:.0%} in {self.streak} validation(s) in a row "
                                f"(weakest {now[0]:.0%})")

    def _log(self, frames: int, elapsed: float, rates: dict[str, tuple[int, int]]) -> None:
        path = self.run.handoffs
        new = not path.is_file()
        with write_failures_reported(path, what="handoff log"):
            with open(path, "a", newline="") as f:
                writer = csv.DictWriter(f, fieldnames=HANDOFF_FIELDS)
                if new:
                    writer.writeheader()
                for key, (won, n) in rates.items():
                    head, label = key.split(": ", 1)
                    writer.writerow({"frames": frames, "elapsed_s": round(elapsed, 1), "head": head,
                                     "handoff": label, "successes": won, "episodes": n})

    def weakest(self) -> dict[str, float]:
        """Each head's weakest handoff at the last validation (heads with handoffs only)."""
        return {h: w for h, w in zip(self.heads, weakest_by_head(self.last, self.heads)) if w >= 0}

    def summary(self) -> str | None:
        """The line the run's summary ends with: which checkpoint evaluation uses, and why."""
        if not self.enabled or self.best is None:
            return None
        return (f"kept for evaluation: {self.run.best} (frames {self.best_frames:,}; weakest handoff "
                f"{self.best[0]:.0%}, mean {self.best[1]:.0%}; validation took {self.seconds:.0f} s)")

    def close(self) -> None:
        if self.enabled:
            self.validator.close()


def read_handoffs(run_dir: str | Path) -> list[dict[str, Any]]:
    """RUN/handoffs.csv's rows (numbers as numbers); [] when the run has none."""
    path = RunDir(Path(run_dir)).handoffs
    if not path.is_file():
        return []
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    return [{**r, "frames": int(r["frames"]), "elapsed_s": float(r["elapsed_s"]), "successes": int(r["successes"]),
             "episodes": int(r["episodes"])} for r in rows]
