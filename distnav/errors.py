"""Errors that reach the user as one line: input errors exit with status 2, failed writes with status 1."""

from __future__ import annotations

from pathlib import Path

from distnav_runtime.errors import BundleError, ConfigError, DistnavError  # noqa: F401 (the shared base, re-exported)


class SceneError(DistnavError):
    """A missing or corrupt mesh, or a scene whose geometry cannot be used."""


class RenderError(DistnavError):
    """No working OpenGL backend, or a renderer that failed."""


def format_bytes(size: int) -> str:
    """``size`` bytes as a short human size ('812 B', '3.4 MB', '1.2 GB'; decimal units, as `df -H`)."""
    value = float(size)
    for unit in ("B", "kB", "MB", "GB"):
        if value < 1000 or unit == "GB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1000
    return f"{value:.1f} TB"  # unreachable; keeps type checkers content


class WriteFailed(DistnavError):
    """A file that could not be written (full disk, quota, read-only file system, ...).

    Nothing half-written is left: the temporary file is removed and an earlier file at :attr:`path`
    (or :attr:`kept`) is intact. Exit status 1: the input was fine, the machine was not.
    :func:`distnav.io.atomic_write` raises it; :func:`distnav.io.write_failure` builds one from an OSError.
    """

    exit_code = 1
    """The CLI's exit status: 1, the run or command failed (not an input error)."""

    def __init__(self, path: str | Path, reason: str, needed: int | None = None, free: int | None = None,
                 kept: str | Path | None = None, written: int | None = None, what: str | None = None):
        self.path = Path(path)
        """The file that could not be written."""
        self.reason = reason
        """Why, in words ('no space left on device', 'read-only file system', ...)."""
        self.needed = needed
        """Estimated size of the file in bytes (None: unknown; see :attr:`written`)."""
        self.free = free
        """Free bytes on the file system of :attr:`path` after the failure (None: unknown)."""
        self.kept = Path(kept) if kept is not None else None
        """The earlier file that is kept intact (None: there was none)."""
        self.written = written
        """Bytes written before the failure, when the size was not known in advance (a lower bound)."""
        self.what = what
        """What the file is ('checkpoint', 'evaluation JSON', ...; None: just the path)."""
        super().__init__(self.message())

    def message(self) -> str:
        """The one line: what could not be written, where, how much space it needs, which file is kept."""
        name = f"{self.what} {self.path}" if self.what else str(self.path)
        if self.needed is not None:
            space = f"needs about {format_bytes(self.needed)}"
        elif self.written:
            space = f"needs more than the {format_bytes(self.written)} written before it failed"
        else:
            space = "size unknown"
        if self.free is not None:
            space += f", {format_bytes(self.free)} free there"
        if self.kept is None:
            kept = "no earlier file there, and nothing half-written left"
        elif self.kept == self.path:
            kept = "the earlier file there is kept, intact"
        else:
            kept = f"{self.kept} is kept, intact"
        return f"could not write {name}: {self.reason} ({space}); {kept}"
