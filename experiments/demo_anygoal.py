"""`make demo`'s second part: train once, go anywhere. One ``--goals any`` run on Task 1, on a frame budget.

Runs the commands a user types (their output and progress are what a user sees): draw Task 1's region
graph, train the regional method with ``--goals any`` (its heads learn every door of their region and
goal poses inside it, told in distance and bearing from the robot), build its embedding database and
selector, draw Task 1's fixed evaluation episodes (start and goal anywhere on the floor, at least 10
actions apart) and evaluate over them, then walk one route the paper never trained: from the goal
room back to the start room. A frame budget, not a clock: the same command trains the same amount on
every machine.

Writes experiments/results/demo_anygoal.json (DEMO_ANYGOAL_RESULTS): the settings, the result over the
episodes (success, SPL, by doors on the shortest path), the frames and minutes of each step, and the
machine; README's any-goal demo paragraph quotes it (tests/test_demo.py keeps them equal). Environment
knobs: DEMO_ANYGOAL_FRAMES, DEMO_ANYGOAL_EPISODES, DEMO_OUT (run folders: <DEMO_OUT>/anygoal).
"""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

from experiments.demo_route import DemoProgress, fmt, machine_line, run_facts, write_record

RESULTS = "experiments/results/demo_anygoal.json"
"""Where the record goes (DEMO_ANYGOAL_RESULTS overrides it)."""


@dataclass(frozen=True)
class AnyGoalDemoSettings:
    """What the any-goal demo trains and evaluates (knobs: :func:`from_env`)."""

    task: str = "1"
    """Task 1: start room → corridor → goal room, a chain of three regions."""
    max_frames: int = 600_000
    """Frame budget of the run (DEMO_ANYGOAL_FRAMES): at 32² it fits the demo's minutes (the any-goal study's
    1,000,000 frames at 64² is the report's budget)."""
    episodes: int = 200
    """Evaluation episodes (DEMO_ANYGOAL_EPISODES), drawn with episode_seed: the issue's 200."""
    episode_seed: int = 0
    walk_from: str = "goal_room"
    """The walk `distnav navigate` shows: a room → room route the paper's training never saw."""
    walk_to: str = "start_room"
    resolution: int = 32
    """Image side, pixels: 32², as the route part (a frame costs about half what it costs at 64²)."""


def from_env(environ: dict[str, str] | os._Environ = os.environ) -> AnyGoalDemoSettings:
    """The defaults of :class:`AnyGoalDemoSettings`, overridden by DEMO_ANYGOAL_FRAMES and DEMO_ANYGOAL_EPISODES."""
    base = AnyGoalDemoSettings()
    return dataclasses.replace(base, max_frames=int(environ.get("DEMO_ANYGOAL_FRAMES", base.max_frames)),
                               episodes=int(environ.get("DEMO_ANYGOAL_EPISODES", base.episodes)))


def train_args(settings: AnyGoalDemoSettings, run: Path) -> list[str]:
    """``distnav train`` arguments: the task's regions, any goal, the robot frame's defaults, A3C's update (the
    demo's three fresh runs were measured with it; PPO's epochs cost more than the demo's minutes allow)."""
    return ["train", "--task", settings.task, "--regions", "task", "--goals", "any", "--algo", "a3c",
            "--resolution", str(settings.resolution), "--max-frames", str(settings.max_frames),
            "--out", str(run), "--force"]


RESULT_KEYS = ("trials", "successes", "success_rate", "spl", "spl_metres", "soft_spl", "final_distance",
               "avg_collisions", "selector_accuracy", "by_doors")
"""What the record keeps of `distnav evaluate --json`'s row."""


def render(record: dict) -> str:
    """The demo's table, as printed at the end (markdown)."""
    settings, row = record["settings"], record["result"]
    doors = row["by_doors"]
    lines = [f"| Task {settings['task']}, --goals any | success | SPL | SPL (m) | Soft-SPL | hits | "
             + " | ".join(f"{b} doors" for b in doors) + " | frames | training min |",
             "|---|---|---|---|---|---|" + "---|" * len(doors) + "---|---|",
             f"| regional | {row['successes']}/{row['trials']} | {row['spl']:.3f} | {fmt(row.get('spl_metres'), '.3f')} | "
             f"{row['soft_spl']:.3f} | "
             f"{fmt(row['avg_collisions'], '.2f')} | "
             + " | ".join(f"{g['successes']}/{g['trials']}" for g in doors.values())
             + f" | {row['frames']:,} | {row['train_s'] / 60:.1f} |"]
    lines.append("\n" + machine_line(record))
    return "\n".join(lines)


STEPS = ["draw the region graph", "train one any-goal run",
         "build its database and selector", "draw the evaluation episodes", "evaluate from anywhere to anywhere",
         "walk a route the paper never trained"]


def planned_steps(settings: AnyGoalDemoSettings) -> list[tuple[str, int | None]]:
    """The any-goal part's steps for :class:`~experiments.demo_route.DemoProgress` (what each does, the frames it trains)."""
    return [(what, settings.max_frames if i == 1 else None) for i, what in enumerate(STEPS)]


def run_anygoal(settings: AnyGoalDemoSettings, out: Path, results: Path, progress: DemoProgress) -> int:
    """The any-goal part: train, evaluate, walk, write ``results``; → the exit status."""
    started = time.perf_counter()
    run = out / "regional"
    episodes = out / f"task{settings.task}-{settings.episodes}-s{settings.episode_seed}.json.gz"
    seconds: dict[str, float] = {}
    try:
        seconds["graph"] = progress.run("scene", "graph", "--task", settings.task, "--png", str(out / "graph.png"),
                                        "--json", str(out / "graph.json"))
        seconds["train"] = progress.run(*train_args(settings, run))
        seconds["build_db"] = progress.run("build-db", "--run", str(run))
        seconds["episodes"] = progress.run("episodes", "--task", settings.task, "--count", str(settings.episodes),
                                           "--seed", str(settings.episode_seed), "--out", str(episodes))
        seconds["evaluate"] = progress.run("evaluate", "--task", settings.task, "--run", str(run), "--episodes",
                                           str(episodes), "--json", str(out / "table.json"))
        seconds["navigate"] = progress.run("navigate", "--run", str(run), "--from", settings.walk_from,
                                           "--to", settings.walk_to)
    except subprocess.CalledProcessError as err:
        print(f"demo: a step failed with exit status {err.returncode}", file=sys.stderr)
        return err.returncode
    facts = run_facts(run)
    table = json.loads((out / "table.json").read_text())
    row = next(iter(table["runs"].values()))
    record = write_record(results, settings, {"result": {**{key: row[key] for key in RESULT_KEYS}, **facts}},
                          seconds, started, facts["precision"], table["settings"], render)
    print(f"\nany-goal part finished in {record['minutes']:.1f} min; wrote {results}; run folder {run}")
    return 0


def main() -> int:
    settings = from_env()
    out = Path(os.environ.get("DEMO_OUT", "runs/demo")) / "anygoal"
    results = Path(os.environ.get("DEMO_ANYGOAL_RESULTS", RESULTS))
    return run_anygoal(settings, out, results, DemoProgress(planned_steps(settings)))


if __name__ == "__main__":
    sys.exit(main())
