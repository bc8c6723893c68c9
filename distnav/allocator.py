"""Keep freed memory in the process: glibc's malloc tuned for a training loop's same-sized tensors.

Every forward and backward pass allocates and frees the same activations again (a PPO minibatch's images alone
are megabytes). glibc serves a block above its mmap threshold (128 KiB at first, raised as such blocks are
freed, at most 32 MiB) with a fresh ``mmap`` and returns it to the kernel when it is freed, and trims the heap's
top whenever 128 KiB of it is free: each pass then faults its activations' pages in again, one zeroed 4 KiB page
at a time, and on a two-core machine most of an encoder pass went to it. Fixed thresholds far above any
activation keep the memory in the heap after its first use: the resident size stays at the peak, which a training
worker reaches on its first update anyway. `make bench` (experiments.bench_update) measures the workers with and
without; the design notes (2026-12-25) give the figures.

:func:`keep_freed_memory` is called by every process that trains or evaluates: a worker's
:func:`~distnav.train.worker.enter_worker_process`, the ``distnav`` command's start. It does nothing where the C
library is not glibc (musl, macOS, Windows), or where ``DISTNAV_ALLOCATOR=system`` asks for malloc's own
defaults (the benchmark's "before").
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

ALLOCATOR_ENV = "DISTNAV_ALLOCATOR"
"""The environment variable that picks the allocator's settings: ``system`` leaves malloc's defaults; unset or
``kept`` (the default), :func:`keep_freed_memory`'s."""
THRESHOLD_BYTES = 1 << 30
"""Blocks up to this size come from the heap, and up to this much free memory stays at its top (glibc's
``M_MMAP_THRESHOLD`` and ``M_TRIM_THRESHOLD``); glibc takes the largest mmap threshold it allows if this is above it."""
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3  # glibc's malloc.h
_tuned = False


def keep_freed_memory() -> bool:
    """Make glibc's malloc keep freed blocks in the heap (fixed mmap and trim thresholds, :data:`THRESHOLD_BYTES`);
    → whether the settings are in force. Idempotent; inherited by processes forked after it."""
    global _tuned
    if _tuned:
        return True
    if os.environ.get(ALLOCATOR_ENV, "kept") == "system" or not sys.platform.startswith("linux"):
        return False
    libc = _glibc()
    if libc is None:
        return False
    mmap_ok = libc.mallopt(_M_MMAP_THRESHOLD, THRESHOLD_BYTES) or libc.mallopt(_M_MMAP_THRESHOLD, 32 << 20)
    _tuned = bool(mmap_ok and libc.mallopt(_M_TRIM_THRESHOLD, THRESHOLD_BYTES))
    return _tuned


def _glibc() -> ctypes.CDLL | None:
    """The process's C library if it is glibc (it has ``gnu_get_libc_version``), else None."""
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        libc.gnu_get_libc_version  # noqa: B018  (glibc only)
    except (OSError, AttributeError):
        return None
    return libc
