"""Starting and watching the worker processes of one training session: spawn, messages, dead workers, shutdown."""

from __future__ import annotations

import os
import queue
import signal
import threading
import time

from distnav.model import RegionModels
from distnav.train.budget import FrameShare
from distnav.train.counters import RebalanceSignals, SharedCounters
from distnav.train.runlog import RunLog
from distnav.train.shared_optim import SharedOptimizer
from distnav.train.worker import WorkerSpec, run_worker


KILLED_HINT = (" (SIGKILL, which on Linux is most often the kernel's out-of-memory killer: `dmesg` says; a lower "
               "--resolution, fewer --envs-per-worker or fewer --workers need less memory)")
"""What a worker killed outright is told with: twelve PPO workers at the default resolution outgrew a laptop's
memory on Task 3 (the design notes, 2026-12-25)."""


class Supervisor:
    """This process's workers (``specs``), forked by the server of ``ctx`` (distnav.train.worker.worker_context),
    each with a message queue and a hand-off queue of its own; their messages go to the run log."""

    def __init__(self, ctx, specs: list[WorkerSpec], counters: SharedCounters, signals: RebalanceSignals,
                 share: FrameShare):
        self.ctx, self.specs = ctx, specs
        self.counters, self.signals, self.share = counters, signals, share
        # One queue per worker: a worker killed in the middle of a message leaves only its own queue unreadable.
        self.channels = [ctx.Queue() for _ in specs]
        self.stop_event = ctx.Event()
        # The shared model and optimizer reach each worker through a queue of its own, not its start arguments:
        # those carry at most ~250 file descriptors to a forked worker, one per shared tensor (Task 3 has ~700).
        # A worker that dies before reading its queue must not keep the trainer from exiting (cancel_join_thread).
        self.handoffs = [ctx.Queue() for _ in specs]
        for handoff in self.handoffs:
            handoff.cancel_join_thread()
        self.processes: list = []

    def start(self, shared: RegionModels, optimizer: SharedOptimizer) -> None:
        """Start the workers, one thread each, and hand each the shared model. Ctrl-C and OMP_NUM_THREADS=1 hold
        meanwhile: the fork server, started with the first worker, inherits both (each worker then sets its own)."""
        restore = None
        if threading.current_thread() is threading.main_thread():
            restore = signal.signal(signal.SIGINT, signal.SIG_IGN)
        threads = os.environ.get("OMP_NUM_THREADS")
        os.environ["OMP_NUM_THREADS"] = "1"
        try:
            for spec, channel, handoff in zip(self.specs, self.channels, self.handoffs):
                p = self.ctx.Process(
                    target=run_worker, args=(spec, handoff, self.counters, self.signals, self.share, channel,
                                             self.stop_event, dict(os.environ)),
                    name=f"distnav-worker-{spec.rank}", daemon=True)
                p.start()
                handoff.put((shared, optimizer))
                self.processes.append(p)
        finally:
            if threads is None:
                os.environ.pop("OMP_NUM_THREADS", None)
            else:
                os.environ["OMP_NUM_THREADS"] = threads
            if restore is not None:
                signal.signal(signal.SIGINT, restore)

    def read(self, log: RunLog) -> str | None:
        """Log every message waiting; → the first failure a worker reported, if any (:func:`handle_messages`)."""
        return handle_messages(self.processes, self.channels, log, self.specs)

    def dead_worker(self) -> str | None:
        """A worker that exited with an error status without reporting (killed, or died in start-up)."""
        for p, spec in zip(self.processes, self.specs):
            if p.exitcode not in (None, 0):
                how = f"was killed by signal {-p.exitcode}" if p.exitcode < 0 else f"exited with status {p.exitcode}"
                if p.exitcode == -signal.SIGKILL:
                    how += KILLED_HINT
                return f"worker {spec.rank} (region {spec.head}) {how}"
        return None

    def all_exited(self) -> bool:
        return all(p.exitcode is not None for p in self.processes)

    def stop(self) -> None:
        """Ask every worker to stop after its update (a second call only raises the flag again)."""
        self.stop_event.set()

    def shutdown(self, log: RunLog, grace: float = 15.0) -> str | None:
        """Let the workers finish their update and exit (reading their last messages); end stragglers.
        → a failure reported meanwhile."""
        failure = None
        deadline = time.time() + grace
        try:
            while any(p.is_alive() for p in self.processes) and time.time() < deadline:
                failure = self.read(log) or failure
                time.sleep(0.05)
        finally:  # also when the log refuses a row (a full disk): no worker outlives the session
            for p in self.processes:
                if p.is_alive():
                    p.terminate()
                p.join(timeout=5)
        return self.read(log) or failure


def handle_messages(processes, channels, log: RunLog, specs: list[WorkerSpec]) -> str | None:
    """Log every message waiting in the workers' queues; → the first failure reported, if any.

    A worker killed by a signal may have died half-way through writing a message, so its queue is
    no longer read (a worker that raised exits normally, after its report is fully written).
    """
    failure = None
    for p, channel in zip(processes, channels):
        if p.exitcode is not None and p.exitcode < 0:
            continue
        while True:
            try:
                item = channel.get_nowait()
            except queue.Empty:
                break
            kind = item[0]
            for message in (item[1] if kind == "batch" else ()):  # a worker's episodes and update since the last
                if message[0] == "episode":
                    log.episode(message[1])
                else:
                    log.update(message[1])
            if kind == "episode":
                log.episode(item[1])
            elif kind == "update":
                log.update(item[1])
            elif kind == "error" and failure is None:
                rank, message, trace = item[1], item[2], item[3]
                head = next(s.head for s in specs if s.rank == rank)
                failure = f"worker {rank} (region {head}) failed: {message}\n{trace.rstrip()}"
    return failure
