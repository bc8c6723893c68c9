"""`make demo`: the whole pipeline on Task 1 with the CPU profile (64² images), in about 15 minutes.

Runs the same commands a user types, so their output (and progress) is what a user sees:
build the scene and its observation cache, train the distributed regional method and the plain
A3C baseline with the same wall-clock budget and the same number of worker processes, build each
run's embedding database and selector, then evaluate both side by side (Table II).

Environment knobs: DEMO_BUDGET (training time per method, default 5m), DEMO_TRIALS (default 50),
DEMO_OUT (default runs/demo), DEMO_PROFILE (default shaped; `paper` for the paper's reward).
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

from experiments.commands import distnav

BUDGET = os.environ.get("DEMO_BUDGET", "5m")
TRIALS = os.environ.get("DEMO_TRIALS", "50")
OUT = Path(os.environ.get("DEMO_OUT", "runs/demo"))
PROFILE = os.environ.get("DEMO_PROFILE", "shaped")
RESOLUTION = "64"


def main() -> int:
    started = time.perf_counter()
    regional, a3c = OUT / "regional", OUT / "a3c"
    try:
        distnav("scene", "build", "--task", "1", "--resolution", RESOLUTION, "--out", str(OUT / "scene"))
        for method, run in (("task", regional), ("none", a3c)):
            distnav("train", "--task", "1", "--regions", method, "--resolution", RESOLUTION,
                    "--profile", PROFILE, "--time-budget", BUDGET, "--out", str(run), "--force")
        for run in (regional, a3c):
            distnav("build-db", "--run", str(run))
        distnav("evaluate", "--task", "1", "--run", str(regional), "--run", str(a3c), "--trials", TRIALS,
                "--json", str(OUT / "table.json"), "--plot", str(OUT / "trajectories.png"))
    except subprocess.CalledProcessError as err:
        print(f"demo: a step failed with exit status {err.returncode}", file=sys.stderr)
        return err.returncode
    print(f"\ndemo finished in {(time.perf_counter() - started) / 60:.1f} min; outputs in {OUT}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
