"""`make demo`: the whole demo — the route part (experiments.demo_route: the regional method beside plain A3C
under the sparse reward) and then the any-goal part (experiments.demo_anygoal: one run that goes from any room to
any room) — under one progress line: a line per step, with the minutes so far and an estimate of those left.

Each part writes its own record (experiments/results/demo.json, demo_anygoal.json; DEMO_RESULTS and
DEMO_ANYGOAL_RESULTS override them); the environment knobs are the parts' own.
"""

from __future__ import annotations

import os
import sys
from pathlib import Path

from distnav.train_config import format_duration
from experiments import demo_anygoal, demo_route


def main() -> int:
    route, anygoal = demo_route.from_env(), demo_anygoal.from_env()
    out = Path(os.environ.get("DEMO_OUT", "runs/demo"))
    progress = demo_route.DemoProgress(demo_route.planned_steps(route) + demo_anygoal.planned_steps(anygoal))
    status = demo_route.run_route(route, out, Path(os.environ.get("DEMO_RESULTS", demo_route.RESULTS)), progress)
    if status:
        return status
    status = demo_anygoal.run_anygoal(anygoal, out / "anygoal",
                                      Path(os.environ.get("DEMO_ANYGOAL_RESULTS", demo_anygoal.RESULTS)), progress)
    if status == 0:
        print(f"\ndemo finished in {format_duration(progress.clock() - progress.started)}")
    return status


if __name__ == "__main__":
    sys.exit(main())
