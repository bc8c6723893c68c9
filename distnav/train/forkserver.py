"""The worker processes' fork server: a fresh interpreter that imports torch and the worker once, then forks
each worker from itself (multiprocessing's ``forkserver`` start method, :func:`worker_context`).

A spawned worker imports torch and distnav itself: 2.6–4 s of CPU each, most of a short run, and about 20 s
on 2 cores before Task 3's 12 workers train. The server is started by the trainer on first use, from a clean
interpreter, so a worker inherits no OpenGL context, thread or trainer state; its environment is the
trainer's (``enter_worker_process`` sets it), its working directory too (multiprocessing sends it). The shared
model and optimizer come through a queue after the start (see ``Supervisor.start``).

The server ignores SIGTERM, which a job scheduler or torchrun sends to the trainer's whole process group: the
trainer stops and saves on it and must still learn how its workers ended; the server leaves when the
trainer does. Its children restore the default (``enter_worker_process``), so a SIGTERM still stops a worker.

Only the fork server imports this module (it is its ``preload``).
"""

import signal

signal.signal(signal.SIGTERM, signal.SIG_IGN)

import distnav.train.worker  # noqa: E402,F401  (the import every worker then shares)
