"""The log of a training run: ``RUN/episodes.csv``, TensorBoard, and the rolling statistics of the progress line.

Written by the trainer's main process only, from the workers' messages. On resume, the rows written
after the checkpoint being resumed are dropped (their training is not in it).
"""

from __future__ import annotations

import collections
import csv
from pathlib import Path

from distnav.io import atomic_write, write_failures_reported
from distnav.runs import EPISODES_NAME, TENSORBOARD_DIR

EPISODE_FIELDS = ["worker", "region", "episode", "length", "return", "success", "collisions", "frames", "wall_time",
                  "rank"]
"""Columns of episodes.csv: one row per finished episode (rank: the machine of a multi-rank run, else 0)."""
ROLLING = 100
"""Episodes the rolling success rate of the progress line and the summary is taken over."""
HEALTH_UPDATES = 50
"""Updates (of all workers together) over which the shared encoder's health is judged."""
COLLAPSED = 0.02
"""The encoder has collapsed when, in each of the last :data:`HEALTH_UPDATES` updates, fewer than this fraction of
its embedding dimensions varied across the rollout's frames (``live_dims``)."""


class RunLog:
    """episodes.csv, TensorBoard and the rolling statistics of the progress line (main process only)."""

    def __init__(self, run_dir: Path | None, heads: list[str], tensorboard: bool, keep_rows: int | None = None,
                 rank: int = 0):
        """``run_dir`` None (a multi-rank run's other ranks): no files; the rows wait in :attr:`pending` for rank 0.
        ``rank``: the machine whose workers' rows this log receives (a row from another rank carries its own)."""
        self.rank = rank
        self.rows = keep_rows or 0
        self.episodes = {h: 0 for h in heads}
        self.recent: dict[str, collections.deque[int]] = {h: collections.deque(maxlen=ROLLING) for h in heads}
        self.pending: list[dict] = []
        self.live: collections.deque[float] = collections.deque(maxlen=HEALTH_UPDATES)  # the last updates' live_dims
        self.file = self.writer = self.tb = None
        self.tensorboard_note: str | None = None
        """Why no TensorBoard event files are written although asked for (None: they are, or were not asked for)."""
        if run_dir is None:
            return
        self.path = run_dir / EPISODES_NAME
        if keep_rows is not None and self.path.is_file():
            self._truncate(keep_rows)
        new = not self.path.is_file()
        fields = EPISODE_FIELDS if new else self._header()  # a run begun before a column was added keeps its columns
        self.file = open(self.path, "a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=fields, extrasaction="ignore")
        if new:
            self.writer.writeheader()
        if tensorboard:
            self.tb, self.tensorboard_note = _summary_writer(run_dir / TENSORBOARD_DIR)

    def _header(self) -> list[str]:
        with open(self.path, newline="") as f:
            return next(csv.reader(f), None) or EPISODE_FIELDS

    def _truncate(self, keep: int) -> None:
        """Drop rows written after the checkpoint being resumed (their training is not in it)."""
        with open(self.path, newline="") as f:
            rows = list(csv.DictReader(f))
        if len(rows) <= keep:
            return

        def write(tmp: Path) -> None:
            with open(tmp, "w", newline="") as out:
                w = csv.DictWriter(out, fieldnames=list(rows[0].keys()) if rows else EPISODE_FIELDS)
                w.writeheader()
                w.writerows(rows[:keep])

        atomic_write(self.path, write)

    def episode(self, row: dict) -> None:
        row = {**row, "rank": row.get("rank", self.rank)}
        if self.writer is None:
            self.pending.append(row)
        else:
            with write_failures_reported(self.path, what="episode log"):  # a full buffer is written out here
                self.writer.writerow(row)
        self.rows += 1
        head = row["region"]
        self.episodes[head] = max(self.episodes[head], row["episode"])
        self.recent[head].append(row["success"])
        if self.tb is not None:
            for key in ("length", "return", "success", "collisions"):
                self.tb.add_scalar(f"{head}/{key}", row[key], row["frames"])

    def update(self, stats: dict) -> None:
        self.live.append(stats["live_dims"])
        if self.tb is not None:
            for key in ("loss", "policy_loss", "value_loss", "entropy", "aux_loss", "grad_norm", "live_dims"):
                self.tb.add_scalar(f"{stats['region']}/train/{key}", stats[key], stats["frames"])

    def encoder_collapsed(self) -> bool:
        """Whether every one of the last :data:`HEALTH_UPDATES` updates saw fewer than :data:`COLLAPSED` of the
        embedding's dimensions vary: the shared encoder gives (nearly) one embedding for every view."""
        return len(self.live) == self.live.maxlen and max(self.live) < COLLAPSED

    def success(self) -> dict[str, float]:
        return {h: sum(r) / len(r) for h, r in self.recent.items() if r}

    def flush(self) -> None:
        """Write the buffered rows and events out; a disk that refuses the rows raises WriteFailed (one line)."""
        if self.file is not None:
            with write_failures_reported(self.path, what="episode log"):
                self.file.flush()
        if self.tb is not None:
            self.tb.flush()

    def close(self) -> None:
        """Flush and close the files (closed even when the disk refuses the last rows: then WriteFailed)."""
        if self.tb is not None:
            self.tb.close()
        if self.file is not None:
            with write_failures_reported(self.path, what="episode log"):
                self.file.close()


def _summary_writer(folder: Path):
    """(TensorBoard's SummaryWriter writing to ``folder``, None), or (None, what went wrong, for the user)."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError as err:
        if err.name == "tensorboard":  # the optional package is absent
            return None, "install the 'tensorboard' package, or pass --no-tensorboard"
        return None, f"TensorBoard did not load ({type(err).__name__}: {err}); pass --no-tensorboard to train without it"
    try:
        return SummaryWriter(str(folder)), None
    except OSError as err:
        return None, f"cannot write {folder}: {err.strerror or err}; pass --no-tensorboard to train without it"
