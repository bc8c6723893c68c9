"""What a training session prints while it runs: a progress line every ``progress_interval``, and a warning
when the shared encoder has collapsed (main process only)."""

from __future__ import annotations

import time
from typing import Callable, Sequence

from distnav.train_config import TrainConfig, format_duration
from distnav.train.runlog import COLLAPSED, HEALTH_UPDATES, RunLog

COLLAPSE_WARNING = ("warning: the shared encoder has collapsed: in each of the last {updates} updates fewer than "
                    "{share:.0%} of its embedding dimensions varied across the views (its last ReLUs are dead), so the "
                    "heads see no image and will not learn from it; train again with a lower --lr (now {lr:g}) or "
                    "--max-grad-norm (now {clip:g})")
"""Printed once a run when :meth:`RunLog.encoder_collapsed` (TensorBoard: <region>/train/live_dims)."""

Echo = Callable[[str], None]


class Progress:
    """The progress line and the collapse warning. ``serving`` (rebalancing, or workers serving several
    regions): the line shows how many workers train each head now; ``enabled`` False: prints nothing (the
    other ranks of a multi-rank run)."""

    def __init__(self, cfg: TrainConfig, heads: list[str], log: RunLog, echo: Echo, frames: int, serving: bool,
                 enabled: bool = True, clock: Callable[[], float] = time.time):
        self.cfg, self.heads, self.log, self.echo = cfg, heads, log, echo
        self.serving, self.enabled, self.clock = serving, enabled, clock
        self.collapse_warned = False
        self.handoffs: Callable[[], dict[str, float]] = dict
        """Each head's weakest handoff at the last validation (the trainer sets it: HandoffWatch.weakest)."""
        self.start(frames)

    def start(self, frames: int) -> None:
        """Count the time to the next line, and the frames per second, from now (``frames`` trained so far)."""
        self.last, self.frames_then = self.clock(), frames

    def tick(self, frames: int, elapsed: float, training: Sequence[int]) -> None:
        """Print the progress line when it is due (``training``: the head each worker trains now), and the
        collapse warning the first time the encoder has collapsed."""
        if not self.enabled:
            return
        now = self.clock()
        if now - self.last >= self.cfg.progress_interval:
            fps = (frames - self.frames_then) / (now - self.last)
            shown = list(training) if self.serving else None
            self.echo(progress_line(elapsed, frames, fps, self.log, self.cfg, self.heads, shown, self.handoffs()))
            self.last, self.frames_then = now, frames
            self.log.flush()
        if not self.collapse_warned and self.log.encoder_collapsed():
            self.collapse_warned = True
            self.echo(COLLAPSE_WARNING.format(updates=HEALTH_UPDATES, share=COLLAPSED, lr=self.cfg.lr,
                                              clip=self.cfg.max_grad_norm))


def progress_line(elapsed: float, frames: int, fps: float, log: RunLog, cfg: TrainConfig, heads: list[str],
                  training: list[int] | None = None, handoffs: dict[str, float] | None = None) -> str:
    """One progress line; ``training`` (rebalancing, workers serving several regions): the head each worker
    trains now, shown as ×workers; ``handoffs``: each head's weakest handoff at the last validation ('door')."""
    success = log.success()
    parts = [f"[{format_duration(elapsed)}] {frames:,} frames {fps:,.0f} f/s"]
    for k, head in enumerate(heads):
        rate = success.get(head)
        workers = f" ×{training.count(k)}" if training is not None else ""
        door = (handoffs or {}).get(head)
        door_text = "" if door is None else f" door {100 * door:.0f}%"
        parts.append(f"{head} {log.episodes[head]} ep {'-' if rate is None else f'{100 * rate:.0f}%'}{door_text}{workers}")
    left = []
    if cfg.time_budget_s is not None:
        left.append(cfg.time_budget_s - elapsed)
    if cfg.max_frames is not None and fps > 0:
        left.append((cfg.max_frames - frames) / fps)
    if cfg.episodes is not None and elapsed > 0:
        rates = [log.episodes[h] / elapsed for h in heads]
        if all(r > 0 for r in rates):
            left.append(max((cfg.episodes - log.episodes[h]) / r for h, r in zip(heads, rates)))
    parts.append(f"left ~{format_duration(min(left))}" if left else "left ?")
    return " | ".join(parts)
