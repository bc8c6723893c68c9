"""Writing files so that a crash, Ctrl-C or a full disk never leaves one half-written (every writer in
distnav uses this)."""

from __future__ import annotations

import contextlib
import errno
import os
import shutil
import tempfile
from pathlib import Path
from typing import Callable

from distnav.errors import WriteFailed

TORCH_WRITE_ERRORS = ("unexpected pos", "inline_container", "PytorchStreamWriter", "file write failed")
"""Fragments of the RuntimeError torch.save raises when the file system refuses its bytes (it gives no errno:
e.g. ``[enforce fail at inline_container.cc:672] . unexpected pos 64 vs 0`` on a full disk)."""


def estimate_bytes(value: object) -> int:
    """Bytes of the arrays, tensors, bytes and strings inside ``value`` (nested dicts, lists and tuples): an
    estimate of the file ``torch.save(value)`` or an h5 file of it writes (headers not counted)."""
    if isinstance(value, dict):
        return sum(estimate_bytes(v) for v in value.values())
    if isinstance(value, (list, tuple)):
        return sum(estimate_bytes(v) for v in value)
    if isinstance(value, (bytes, bytearray)):
        return len(value)
    if isinstance(value, str):
        return len(value.encode())
    if hasattr(value, "element_size") and hasattr(value, "nelement"):  # a torch tensor, without importing torch
        return int(value.element_size() * value.nelement())
    nbytes = getattr(value, "nbytes", None)  # a numpy array
    return int(nbytes) if isinstance(nbytes, int) else 0


def _free_bytes(path: Path) -> int | None:
    try:
        return shutil.disk_usage(path if path.is_dir() else path.parent).free
    except OSError:
        return None


def write_failure(err: BaseException, path: Path, tmp: Path | None = None, size: int | None = None,
                  what: str | None = None) -> WriteFailed | None:
    """The :class:`WriteFailed` that ``err``, raised while writing ``path`` (through ``tmp``), means; None
    when ``err`` is not a failed write (a bug, Ctrl-C: the caller re-raises it).

    A write failure is any OSError (ENOSPC, EDQUOT, EROFS, EACCES, EIO, ...; h5py raises OSError too) or
    torch's RuntimeError of a refused write (:data:`TORCH_WRITE_ERRORS`). ``size``: the file's estimated
    bytes, for the message (None: the temporary file's size at the failure is quoted as a lower bound).
    Call it before removing ``tmp``.
    """
    if isinstance(err, OSError):
        code = err.errno
        reason = os.strerror(code).lower() if code else (str(err).strip().splitlines() or ["write failed"])[0]
    elif isinstance(err, RuntimeError) and any(part in str(err) for part in TORCH_WRITE_ERRORS):
        code, reason = None, None
    else:
        return None
    path = Path(path)
    written = None
    if tmp is not None:
        try:
            stat = Path(tmp).stat()
            # Bytes on disk, not the length: a file sized up front (the cache) is sparse where the disk ran out.
            written = min(stat.st_size, stat.st_blocks * 512)
        except OSError:
            pass
    free = _free_bytes(path)
    if reason is None:  # torch says only that the stream broke: a full disk is by far the usual cause
        need = size if size is not None else (written or 0) + 1
        full = free is not None and free + (written or 0) < need + (1 << 20)
        first = (str(err).strip().splitlines() or [""])[0]
        reason = os.strerror(errno.ENOSPC).lower() if full else f"the write failed ({first})"
    if free is not None and written:
        free += written  # the temporary file is about to be removed: its bytes are free again
    kept = path if path.exists() else None
    return WriteFailed(path, reason, needed=size, free=free, kept=kept, written=None if size else written, what=what)


def save_torch(value: object, path: Path) -> None:
    """``torch.save(value)`` into ``path`` through a Python file object. Given a file name, torch's own
    writer keeps the file open after a failed write (a full disk): the temporary file's space would stay
    taken after it is removed, until the process ends; a Python file is closed on the way out."""
    import torch  # only the writers of .pt files need it

    with open(path, "wb") as f:
        torch.save(value, f)


@contextlib.contextmanager
def write_failures_reported(path: Path, tmp: Path | None = None, size: int | None = None, what: str | None = None):
    """Within the block, a failed write of ``path`` (through ``tmp``; see :func:`write_failure`) becomes a
    :class:`WriteFailed`; other errors pass unchanged. For writers that cannot use :func:`atomic_write`
    (e.g. the observation cache, filled by several processes); removing ``tmp`` is the caller's job."""
    try:
        yield
    except (OSError, RuntimeError) as err:
        failure = write_failure(err, Path(path), tmp, size, what)
        if failure is None:
            raise
        raise failure from None


def atomic_write(path: Path, write: Callable[[Path], object], size: int | None = None, what: str | None = None) -> None:
    """Call ``write(tmp_path)`` then rename the temporary file onto ``path`` (never half-written).

    The temporary file lies beside ``path`` (same file system, so the rename is atomic); on any error
    it is removed and ``path`` keeps its earlier content. A refused write (full disk, quota, read-only
    file system: :func:`write_failure`) raises :class:`~distnav.errors.WriteFailed`, one line naming
    ``what`` (e.g. 'checkpoint'), ``path``, ``size`` (estimated bytes) and the file kept.
    """
    path = Path(path)
    tmp: Path | None = None
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, name = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=path.suffix, dir=path.parent)
        tmp = Path(name)
        os.close(fd)
        write(tmp)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp creates 0600; give the file the usual mode
        os.replace(tmp, path)
    except BaseException as err:
        failure = write_failure(err, path, tmp, size, what)
        if tmp is not None:
            tmp.unlink(missing_ok=True)
        if failure is not None:
            raise failure from None
        raise
