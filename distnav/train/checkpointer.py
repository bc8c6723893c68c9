"""The checkpoints of a training session: when the next periodic one is due, writing it, keeping the last few.

``RUN/checkpoint.pt`` always holds the latest state; each periodic checkpoint is also kept as
``RUN/checkpoints/frames-<frames>.pt`` (the last ``keep_checkpoints`` of them). A checkpoint that cannot
be written (a full disk) is one :class:`~distnav.errors.WriteFailed` line naming the file, the space it
needs and the checkpoint kept; no temporary file is left and the earlier checkpoint is intact.
"""

from __future__ import annotations

import shutil
import time
from pathlib import Path
from typing import Callable

from distnav.errors import WriteFailed
from distnav.io import atomic_write
from distnav.runs import RunDir

FIRST_CHECKPOINT_S = 60.0
"""The first periodic checkpoint comes this soon (or at ``checkpoint_interval`` if shorter): a run killed
in its first minutes can still be resumed."""

WriteCheckpoint = Callable[[Path, dict, str], None]
"""``write(path, state, status)``: save the session's model, optimizer and ``state`` (the counters) to ``path``."""


class Checkpointer:
    """The periodic and final checkpoints of one session. ``state()`` gives the counters to save (called only
    when one is written); ``enabled`` False (the other ranks of a multi-rank run): rank 0 writes them."""

    def __init__(self, run_dir: Path, interval_s: float, keep: int, write: WriteCheckpoint,
                 state: Callable[[], dict], enabled: bool = True, clock: Callable[[], float] = time.time):
        self.run, self.interval_s, self.keep = RunDir(run_dir), interval_s, keep
        self.write, self.state, self.enabled, self.clock = write, state, enabled, clock
        self.latest = self.run.checkpoint
        """The checkpoint that holds the latest state saved (RUN/checkpoint.pt)."""
        self.start()

    def start(self) -> None:
        """Count the time to the first periodic checkpoint from now (the session's workers have started)."""
        self.next_at = self.clock() + min(FIRST_CHECKPOINT_S, self.interval_s)

    def tick(self) -> None:
        """Write a periodic checkpoint when one is due."""
        now = self.clock()
        if now >= self.next_at:
            self.save("periodic")
            self.next_at = now + self.interval_s

    def save(self, status: str) -> Path:
        """Write RUN/checkpoint.pt (a periodic one also into RUN/checkpoints/, keeping the last few); → its path.
        Raises WriteFailed (one line) when the disk refuses it; the earlier checkpoint is then kept."""
        if not self.enabled:
            return self.latest
        state, latest = self.state(), self.latest
        try:
            if status == "periodic" and self.keep > 0:
                history = self.run.periodic_checkpoint(state["frames"])
                self.write(history, state, status)
                atomic_write(latest, lambda tmp: shutil.copyfile(history, tmp), size=history.stat().st_size,
                             what="checkpoint")
                for old in self.run.kept_checkpoints()[: -self.keep]:
                    old.unlink(missing_ok=True)
            else:
                self.write(latest, state, status)
        except WriteFailed as err:
            raise self._refused(err) from None
        return latest

    def _refused(self, err: WriteFailed) -> WriteFailed:
        """``err`` saying which checkpoint is kept (RUN/checkpoint.pt, when a periodic copy failed) and, where the
        write did not estimate it, the space needed: the size of that checkpoint."""
        kept = self.run.checkpoint if self.run.checkpoint.is_file() else err.kept
        needed = err.needed
        if needed is None and kept is not None:
            needed = kept.stat().st_size
        return WriteFailed(err.path, err.reason, needed=needed, free=err.free, kept=kept,
                           written=None if needed is not None else err.written, what="checkpoint")
