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
    with subprocess.Popen(command) as process:
        try:
            status = process.wait()
        except KeyboardInterrupt:
            # Ctrl-C reached the command too (one process group): a training stops its workers and writes its
            # final checkpoint. subprocess.run would SIGKILL it here, and the last periodic checkpoint would stand.
            process.wait()
            raise
    if status:
        raise subprocess.CalledProcessError(status, command)
    print(f"  ({time.perf_counter() - start:.0f} s)", flush=True)
