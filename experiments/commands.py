"""What the experiment scripts share: running a distnav command exactly as a user types it."""

from __future__ import annotations

import shlex
import subprocess
import sys
import time
from pathlib import Path


def distnav(*args: str) -> None:
    """Run ``distnav ARGS`` from this venv, echoing the command and its duration; a failure raises
    subprocess.CalledProcessError (the scripts stop and exit with its status)."""
    command = [str(Path(sys.executable).with_name("distnav")), *args]
    print(f"\n$ distnav {shlex.join(args)}", flush=True)
    start = time.perf_counter()
    run_command(command)
    print(f"  ({time.perf_counter() - start:.0f} s)", flush=True)


def run_command(command: list[str]) -> None:
    """Run ``command`` to its end; a failure raises subprocess.CalledProcessError. On Ctrl-C, which reaches the
    command too (one process group), wait for it to stop on its own (a training stops its workers and writes its
    final checkpoint), then raise: subprocess.run would SIGKILL it, and the last periodic checkpoint would stand."""
    with subprocess.Popen(command) as process:
        try:
            status = process.wait()
        except KeyboardInterrupt:
            process.wait()
            raise
    if status:
        raise subprocess.CalledProcessError(status, command)
