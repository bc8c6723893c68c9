"""The exported navigator against the run it came from, on a real trained run (the demo's by default).

Exports the run (`distnav export`), then evaluates the run and its bundle side by side with greedy actions and
the same seed (`distnav evaluate --run RUN --bundle BUNDLE --greedy`): the runtime must cross exactly as often,
by the same paths. Then a parity walk (distnav.nav.bundle.compare_navigators) of ``--steps`` frames. Writes
experiments/results/export_check.json.

    python -m experiments.export_check                       # runs/demo/regional on Task 2
    python -m experiments.export_check --run RUN --task 1 --trials 100
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from distnav.io import atomic_write
from experiments.commands import distnav

RESULTS = Path(__file__).parent / "results" / "export_check.json"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.export_check", description=__doc__.split("\n\n")[0])
    p.add_argument("--run", default="runs/demo/regional")
    p.add_argument("--task", default="2")
    p.add_argument("--trials", type=int, default=50)
    p.add_argument("--steps", type=int, default=300, help="Frames of the parity walk")
    p.add_argument("--out", type=Path, default=RESULTS)
    args = p.parse_args(argv)

    from distnav.nav.bundle import compare_navigators, record_trajectory
    from distnav.nav.navigator import Navigator as TorchNavigator
    from distnav.runs import open_run
    from distnav_runtime import Navigator

    with tempfile.TemporaryDirectory() as tmp:
        bundle, table = Path(tmp) / "navigator", Path(tmp) / "table.json"
        distnav("export", "--run", args.run, "--out", str(bundle))
        sizes = {p.name: p.stat().st_size for p in sorted(bundle.iterdir())}
        distnav("evaluate", "--task", args.task, "--run", args.run, "--bundle", str(bundle), "--greedy",
                "--trials", str(args.trials), "--no-references", "--json", str(table))
        rows = list(json.loads(table.read_text())["runs"].values())
        trained = open_run(args.run, args.task, precision="fp32")
        nav = TorchNavigator.from_run(trained, sample=False)
        walk = record_trajectory(trained.world, args.steps, seed=0)
        parity = compare_navigators(nav, Navigator.load(bundle), walk,
                                    task_goal=None if trained.any_goal else trained.world.goal_xyt,
                                    goal=trained.world.region_names[-1] if trained.any_goal else None)
    keys = ("successes", "trials", "spl", "avg_length", "avg_collisions", "final_distance")
    record = {"run": args.run, "task": args.task, "greedy": True, "bundle_bytes": sizes,
              "run_row": {k: rows[0][k] for k in keys}, "bundle_row": {k: rows[1][k] for k in keys},
              "same_result": all(rows[0][k] == rows[1][k] for k in keys),
              "parity": {**vars(parity), "passed": parity.passed()}}
    atomic_write(args.out, lambda path: path.write_text(json.dumps(record, indent=1) + "\n"))
    print(json.dumps(record, indent=1))
    return 0 if record["same_result"] and parity.passed() else 1


if __name__ == "__main__":
    sys.exit(main())
