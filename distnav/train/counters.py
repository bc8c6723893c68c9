"""What the trainer's processes share besides the model: the run's counters (saved in checkpoints, summed over
the ranks) and the signals rebalancing reads (not saved). Both built from a multiprocessing context."""

from __future__ import annotations

from typing import Any, Sequence

COUNTS: dict[str, str] = {
    "frames": "run",
    "updates": "run",
    "episodes": "head",
    "head_frames": "head",
    "worker_episodes": "worker",
}
"""The counters a checkpoint saves, in the order of :meth:`SharedCounters.flat`, and what each counts per: the
whole run (one number), each head (a list) or each worker (a list)."""


class SharedCounters:
    """The run's counters, which workers update under a lock and every process reads (:data:`COUNTS`).

    ``frames`` and ``updates`` over the whole run; ``episodes[k]`` the finished episodes of head k (a
    region, or the A3C baseline's one model), ``head_frames[k]`` the frames spent on it;
    ``worker_episodes[rank]`` the episodes of one worker. ``start``: the counts a resumed run saved.
    """

    frames: Any
    """Shared int64 (``.value``), like ``updates``; the lists are shared int64 arrays (set from :data:`COUNTS`)."""
    updates: Any
    episodes: Any
    head_frames: Any
    worker_episodes: Any

    def __init__(self, ctx, num_heads: int, num_workers: int, start: dict | None = None):
        start = start or {}
        sizes = {"head": num_heads, "worker": num_workers}
        self.lock = ctx.Lock()
        for name, per in COUNTS.items():
            if per == "run":
                setattr(self, name, ctx.Value("q", int(start.get(name, 0)), lock=False))
            else:  # a run resumed with another number of workers (of ranks) keeps the first ones' counts
                values = (list(start.get(name, [])) + [0] * sizes[per])[: sizes[per]]
                setattr(self, name, ctx.Array("q", values, lock=False))

    def add_update(self, frames: int, head: int = 0) -> int:
        """Count one update of ``frames`` frames of head ``head``; → the total frames after it."""
        with self.lock:
            self.frames.value += frames
            self.head_frames[head] += frames
            self.updates.value += 1
            return self.frames.value

    def finish_episode(self, head: int, rank: int) -> tuple[int, int]:
        """Count one finished episode; → (its number in its region, its number for the worker), from 1."""
        with self.lock:
            self.episodes[head] += 1
            self.worker_episodes[rank] += 1
            return self.episodes[head], self.worker_episodes[rank]

    def peek(self) -> dict:
        """Every counter, read without the lock (a worker's budget check: a count one update late is fine)."""
        return {name: int(part.value) if COUNTS[name] == "run" else list(part)
                for name, part in ((name, getattr(self, name)) for name in COUNTS)}

    def snapshot(self) -> dict:
        """Every counter, read under the lock; without it when a worker killed while holding it keeps it held."""
        locked = self.lock.acquire(timeout=2.0)
        try:
            return self.peek()
        finally:
            if locked:
                self.lock.release()

    def flat(self) -> list[int]:
        """Every counter in one list, in :data:`COUNTS` order (for summing over the ranks of a multi-machine run)."""
        snap = self.snapshot()
        return [v for name in COUNTS for v in ([snap[name]] if COUNTS[name] == "run" else snap[name])]

    def add_flat(self, values: Sequence[int]) -> None:
        """Add a list shaped like :meth:`flat` (the other ranks' increments)."""
        given = iter(values)
        with self.lock:
            for name in COUNTS:
                part = getattr(self, name)
                if COUNTS[name] == "run":
                    part.value += next(given)
                else:
                    for i in range(len(part)):
                        part[i] += next(given)


class RebalanceSignals:
    """What rebalancing reads, not saved: each head's rolling success as the main process last computed it
    (``rolling[k]``, over ``rolling_n[k]`` episodes), its weakest handoff at the last validation (``handoff[k]``,
    −1 before one; distnav.train.handoffs), and the head each worker trains now (``training[rank]``, −1 before its
    first update; the progress line shows it). ``ctx`` None: plain lists, for a worker loop run
    in the calling process."""

    def __init__(self, ctx, num_heads: int, num_workers: int):
        if ctx is None:
            self.rolling, self.rolling_n, self.training = [0.0] * num_heads, [0] * num_heads, [-1] * num_workers
            self.handoff = [-1.0] * num_heads
            return
        self.handoff = ctx.Array("d", [-1.0] * num_heads, lock=False)
        self.rolling = ctx.Array("d", [0.0] * num_heads, lock=False)
        self.rolling_n = ctx.Array("q", [0] * num_heads, lock=False)
        self.training = ctx.Array("q", [-1] * num_workers, lock=False)

    def publish(self, recent: Sequence[Sequence[int]]) -> None:
        """Hand the workers each head's rolling success: ``recent[k]``, head k's last episodes' success (0/1)."""
        for k, outcomes in enumerate(recent):
            self.rolling_n[k] = len(outcomes)
            self.rolling[k] = sum(outcomes) / len(outcomes) if outcomes else 0.0

    def publish_handoffs(self, weakest: Sequence[float]) -> None:
        """Hand the workers each head's weakest handoff rate (−1: none measured)."""
        for k, rate in enumerate(weakest):
            self.handoff[k] = rate
