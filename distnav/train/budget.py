"""The run's budgets: the one stop rule that the trainer, every worker and ``--resume`` ask.

:class:`Budget` says whether the counts so far (frames, episodes per head) and the wall time have used
up a budget: the first reached ends the run. :class:`FrameShare` is what keeps a run on several ranks
within its frame budget: a rank learns the other ranks' frames only at a synchronisation, so between two
it trains at most its share (its workers' fraction) of the frames the run had left at the last one.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

from distnav.train_config import TrainConfig, format_duration

NO_LIMIT = 2**62
"""The frame limit of a run without a frame budget (an int64 shared value: never reached)."""


@dataclass(frozen=True)
class Budget:
    """The run's budgets (TrainConfig's max_frames, time_budget, episodes); None: not set."""

    max_frames: int | None = None
    """Total frames over all workers (and ranks)."""
    time_s: float | None = None
    """Training wall time, seconds (over every session of the run)."""
    time_text: str | None = None
    """The time budget as the user gave it ('30m'), for the message."""
    episodes: int | None = None
    """Episodes per head."""

    @classmethod
    def of(cls, cfg: TrainConfig) -> "Budget":
        return cls(cfg.max_frames, cfg.time_budget_s, cfg.time_budget, cfg.episodes)

    def heads_done(self, episodes: Sequence[int]) -> list[bool]:
        """Which heads have their episode budget (an empty list without one)."""
        return [] if self.episodes is None else [n >= self.episodes for n in episodes]

    def reached(self, counters: Mapping, elapsed: float, heads: Iterable[int] | None = None) -> str | None:
        """Which budget ``counters`` (``frames``, ``episodes`` per head) and ``elapsed`` seconds have used up, as
        words, or None. ``heads``: the heads whose episodes count (a worker's own regions; None: every head)."""
        frames = counters["frames"]
        if self.max_frames is not None and frames >= self.max_frames:
            return f"the frame budget is reached ({frames:,} ≥ {self.max_frames:,} frames)"
        if self.time_s is not None and elapsed >= self.time_s:
            return f"the time budget is reached ({format_duration(elapsed)} ≥ {self.time_text})"
        done = self.heads_done(counters["episodes"])
        if done and all(done[h] for h in (range(len(done)) if heads is None else heads)):
            return f"every region has its {self.episodes} episodes"
        return None


class FrameShare:
    """The frames this rank may train before the next synchronisation; its workers wait while they are used.

    At each synchronisation (:meth:`renew`) the run's frames are known on every rank; this rank may then
    go on until its count reaches them plus ``fraction`` (its workers' share of the run's) of the frames
    left. The shares of all ranks add up to what is left, and a worker checks before each update, so the
    run ends within one update per worker of its budget. On one rank the fraction is 1: the share is the
    frame budget itself, which :class:`Budget` stops at first. Built from a multiprocessing context: the
    limit is shared with the workers."""

    def __init__(self, ctx, max_frames: int | None, fraction: float, frames: int):
        self.max_frames, self.fraction = max_frames, fraction
        self.limit = ctx.Value("q", NO_LIMIT, lock=False)
        self.renew(frames)

    def renew(self, frames: int) -> None:
        """The run has ``frames`` frames in all (at a synchronisation, or the start): give this rank its share of
        the rest."""
        if self.max_frames is None:
            self.limit.value = NO_LIMIT
        else:  # rounded up: a share of the last few frames is still one update, so no rank waits for ever
            self.limit.value = frames + math.ceil(self.fraction * max(self.max_frames - frames, 0))

    def used(self, frames: int) -> bool:
        """Whether this rank's count ``frames`` (the run's at the last synchronisation, plus its own since) has used
        its share."""
        return frames >= self.limit.value
