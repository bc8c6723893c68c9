"""Which head a worker trains next, and the environments it trains each head on.

The worker loop (distnav.train.worker) asks its scheduler for the head of each update and for that head's
batch of environments. :class:`HeadScheduler` trains the worker's own regions in turn;
:class:`RebalancingScheduler` (``rebalance``) lends a worker whose region is learnt to the regions still
learning. Another way of choosing what a worker trains (any-goal targets, say) is another scheduler class:
the loop does not change.
"""

from __future__ import annotations

from typing import Callable, Sequence

from distnav.model import RegionModels
from distnav.train.counters import RebalanceSignals
from distnav.train.rollout import EnvBatch
from distnav.train.runlog import ROLLING

OTHER_HEAD_SEED = 7919
"""A worker's environments of head h other than its own are seeded ``seed + OTHER_HEAD_SEED·(h + 1)``."""


class HeadScheduler:
    """A worker's own heads (``homes``) in turn, one update each, skipping those whose episode budget is used
    (all used: all again); and one batch of environments per head, opened on the head's first update and kept
    between updates, so each head's episodes pause and go on where they stopped."""

    def __init__(self, rank: int, own: int, homes: tuple[int, ...], seed: int,
                 open_envs: Callable[[int], list], signals: RebalanceSignals,
                 heads_done: Callable[[], list[bool]]):
        """``own``: the worker's head (its environments get the worker's ``seed``); ``open_envs(h)``: new
        environments confined to head h's region; ``heads_done()``: which heads have their episode budget."""
        self.rank, self.own, self.homes, self.seed = rank, own, homes, seed
        self.open_envs, self.signals, self.heads_done = open_envs, signals, heads_done
        self.batches: dict[int, EnvBatch] = {}

    @property
    def heads(self) -> tuple[int, ...]:
        """The heads this worker may train (its local copy of the model holds these)."""
        return self.homes

    def next(self, update: int) -> int:
        """The head of this worker's update number ``update`` (0, 1, …), also shown in ``signals.training``."""
        done = self.heads_done()
        homes = [h for h in self.homes if not (done and done[h])] or self.homes
        head = self.choose(homes[update % len(homes)], update, done)
        self.signals.training[self.rank] = head
        return head

    def choose(self, home: int, update: int, done: list[bool]) -> int:
        """The head to train when it is ``home``'s turn: ``home``."""
        return home

    def envs(self, head: int, model: RegionModels) -> EnvBatch:
        """Head ``head``'s batch of environments (opened and reset from its seed on first use)."""
        if head not in self.batches:
            seed = self.seed if head == self.own else self.seed + OTHER_HEAD_SEED * (head + 1)
            self.batches[head] = EnvBatch(self.open_envs(head), seed, model)
        return self.batches[head]

    def close(self) -> None:
        for batch in self.batches.values():
            batch.close()


class RebalancingScheduler(HeadScheduler):
    """As :class:`HeadScheduler`, but a worker whose region is learnt trains the regions still learning
    (:func:`choose_head`); it may train every head."""

    def __init__(self, *args, num_heads: int, threshold: float, home_every: int, **kwargs):
        super().__init__(*args, **kwargs)
        self.num_heads, self.threshold, self.home_every = num_heads, threshold, home_every

    @property
    def heads(self) -> tuple[int, ...]:
        return tuple(range(self.num_heads))

    def choose(self, home: int, update: int, done: list[bool]) -> int:
        return choose_head(home, self.rank, update, self.signals.rolling, self.signals.rolling_n, self.threshold,
                           self.home_every, done, self.signals.handoff)


def choose_head(home: int, rank: int, update: int, rolling: Sequence[float], rolling_n: Sequence[int],
                threshold: float | None, home_every: int, done: Sequence[bool] = (),
                handoff: Sequence[float] = ()) -> int:
    """The head a worker trains in its next update (rebalancing; ``threshold`` None: always ``home``).

    A head is *learnt* when its rolling success over the last :data:`ROLLING` episodes is at least
    ``threshold`` and so is its weakest handoff at the last validation (``handoff[h]``; −1 or absent: not
    validated yet, the rolling rate alone decides) — or when its episode budget is used (``done``). A rolling
    rate over random starts can stay high while the one start a route needs (its entry door) is lost. A worker whose home head is still
    learning stays home. Once it is learnt, the worker trains the heads still learning — spread
    evenly, worker ``rank`` takes the ``rank``-th of them, weakest first — except one update in
    ``home_every``, which it spends at home, so its head's success stays measured and a head that
    falls back below the threshold gets its worker back."""
    if threshold is None:
        return home

    def learnt(h: int) -> bool:
        validated = h >= len(handoff) or handoff[h] < 0 or handoff[h] >= threshold
        return (h < len(done) and done[h]) or (rolling_n[h] >= ROLLING and rolling[h] >= threshold and validated)

    if not learnt(home) or update % home_every == 0:
        return home
    learning = sorted((h for h in range(len(rolling)) if not learnt(h)),
                      key=lambda h: (rolling[h] if rolling_n[h] else 0.0, h))
    return learning[rank % len(learning)] if learning else home
