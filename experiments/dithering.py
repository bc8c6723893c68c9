"""Where a success's extra actions go: turns, reversals and bumps of runs over a task's fixed episodes.

Each run is evaluated with `distnav evaluate`'s own evaluator (distnav.nav.evaluate, actions sampled, the
settings' defaults) over one episodes file (`distnav episodes`), beside the shortest-path oracle, and each
successful trial's actions are counted: turns (in the first ten actions, the last ten and between), turn
reversals (a left right after a right, or the other way: one undoes the other), same-way double turns, the turns
beyond what each run of turns on the spot nets (:func:`turn_run_counts`), left against right, and hits. Writes a JSON (``--out``) with the settings, a row per run (its evaluation summary,
these counts a success, its training options and frames) and the machine, and prints the table.

    python -m experiments.dithering --task 1 --episodes runs/episodes/task1-200-s0.json.gz \\
        --run runs/reproduce/task1/shaped-any/regional-noaux-s1 --run runs/probe/t1-any-ent0 \\
        --out experiments/results/dithering/task1-64.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from distnav.io import atomic_write
from distnav.nav.metrics import TURNS
from distnav.world.grid import FORWARD, LEFT, RIGHT

KEYS = ("trials", "successes", "spl", "spl_metres", "avg_length", "avg_turns", "avg_collisions")
"""What a row keeps of the evaluation's summary."""


SWITCH_WINDOW = 5
"""A turn counts as after a switch when it comes within this many actions of the step whose head changed."""


def turn_runs(actions: list[int]) -> list[tuple[int, int]]:
    """The maximal runs of consecutive turns of a trial, as (first index, length)."""
    runs, i = [], 0
    while i < len(actions):
        if actions[i] in TURNS:
            j = i
            while j < len(actions) and actions[j] in TURNS:
                j += 1
            runs.append((i, j - i))
            i = j
        else:
            i += 1
    return runs


def turn_run_counts(actions: list[int]) -> dict[str, int]:
    """Of a trial's runs of turns on the spot: the turns beyond what each run's net rotation needs (a run netting
    r quarter-turns left needs min(r, 4 − r) turns: LLL for R wastes two, LR two, LL none), the runs of three
    turns one way (where one turn the other way would do), and the runs that follow the previous one after a
    single other action (turn, one move, turn: a zig-zag)."""
    runs = turn_runs(actions)
    excess = three_for_one = zigzags = 0
    for index, (start, length) in enumerate(runs):
        run = actions[start:start + length]
        net = (run.count(LEFT) - run.count(RIGHT)) % 4
        excess += length - min(net, 4 - net)
        three_for_one += length == 3 and len(set(run)) == 1
        if index and start - sum(runs[index - 1]) == 1:
            zigzags += 1
    return {"excess_turns": excess, "three_for_one": three_for_one, "one_move_apart": zigzags}


def repeat_hits(taken, poses) -> int:
    """Hits right after a hit: forwards that left the pose unchanged (``poses``: the (actions + 1,) pose indices
    visited) when the forward before them had too — on the lattice, the same forward against the same obstacle."""
    blocked = [int(a) == FORWARD and int(poses[i + 1]) == int(poses[i]) for i, a in enumerate(taken)]
    return sum(b and a for a, b in zip(blocked, blocked[1:]))


def turn_counts(taken: list[int] | np.ndarray, selected=None, true_regions=None, poses=None) -> dict[str, int | None]:
    """One trial's actions → its turns (all; in the first ten, the last ten), left and right turns, reversals
    (a turn undone by the next action) and same-way double turns; with the region whose head chose each action
    (``selected``) and the region the robot stood in (``true_regions``), also the head switches, the turns within
    :data:`SWITCH_WINDOW` actions of a switch, and the turns a head chose outside its region (None without them); with
    the poses visited (``poses``), the hits right after a hit (:func:`repeat_hits`)."""
    actions = [int(a) for a in taken]
    turns = [i for i, a in enumerate(actions) if a in TURNS]
    pairs = list(zip(actions, actions[1:]))
    counts: dict[str, int | None] = {
        "turns": len(turns), "turns_first10": sum(i < 10 for i in turns),
        "turns_last10": sum(i >= len(actions) - 10 for i in turns),
        "left": actions.count(LEFT), "right": actions.count(RIGHT),
        "reversals": sum(pair in ((LEFT, RIGHT), (RIGHT, LEFT)) for pair in pairs),
        "double_turns": sum(pair in ((LEFT, LEFT), (RIGHT, RIGHT)) for pair in pairs),
        **turn_run_counts(actions),
        "switches": None, "turns_after_switch": None, "turns_off_region": None,
        "repeat_hits": None if poses is None or len(poses) != len(actions) + 1 else repeat_hits(actions, poses)}
    if selected is not None and len(selected) == len(actions):
        heads = [int(r) for r in selected]
        switches = [i for i in range(1, len(heads)) if heads[i] != heads[i - 1]]
        counts["switches"] = len(switches)
        counts["turns_after_switch"] = sum(any(0 <= i - s < SWITCH_WINDOW for s in switches) for i in turns)
        if true_regions is not None and len(true_regions) == len(actions):
            counts["turns_off_region"] = sum(heads[i] != int(true_regions[i]) for i in turns)
    return counts


def per_success(trials) -> dict[str, float | None]:
    """The mean of :func:`turn_counts` over the successful trials (None without one, or where no trial has it)."""
    counts = [turn_counts(t.taken, getattr(t, "selected", None), getattr(t, "true_regions", None),
                          getattr(t, "poses", None)) for t in trials if t.success]
    if not counts:
        return dict.fromkeys(turn_counts([]), None)
    means: dict[str, float | None] = {}
    for key in counts[0]:
        values = [v for c in counts if (v := c[key]) is not None]
        means[key] = float(np.mean(values)) if values else None
    return means


def study(task: str, runs: list[str], episodes: str, temperature: float = 1.0, after_hit: str | None = None) -> dict:
    """Evaluate ``runs`` and the references over ``episodes`` (actions sampled at ``temperature``; ``after_hit``:
    the rule for every run, None: each run's own) → the JSON's rows."""
    from distnav.nav.evaluate import evaluate
    from distnav.nav.settings import DEFAULTS

    settings = DEFAULTS.replace(episodes=episodes, temperature=temperature, after_hit=after_hit)
    report = evaluate(task, runs, settings, progress=False)
    rows = []
    for row in report.rows:
        if row.name == "uniform random":
            continue
        record = row.record or {}
        resolution = row.world.task.agent.resolution if row.world is not None and row.kind == "run" else None
        rows.append({"run": row.run_dir or row.name, "resolution": resolution, **{k: row.summary.get(k) for k in KEYS},
                     "per_success": per_success(row.trials), "train_options": record.get("train_options"),
                     "frames": record.get("frames")})
    return {"task": task, "settings": report.settings, "rows": rows}


def _cell(value, spec: str = ".1f") -> str:
    return "–" if value is None else format(value, spec)


def render(result: dict) -> str:
    """The rows as a markdown table (formatting only)."""
    head = ("| run | image | options | frames | success | SPL | SPL (m) | actions | turns | first 10 | last 10 | "
            "reversals | double turns | excess turns | three for one | one move apart | left / right | hits | "
            "hits after a hit | head switches | turns after a switch | turns off the head's region |")
    lines = [head, "|" + "---|" * (head.count("|") - 1)]
    for row in result["rows"]:
        s, f = row["per_success"], _cell
        options = " ".join(row["train_options"]) if row["train_options"] else ("–" if row["frames"] is None
                                                                                  else "defaults")
        image = "–" if row["resolution"] is None else f"{row['resolution']}²"
        lines.append(f"| {row['run']} | {image} | {options} | {f(row['frames'], ',')} | {row['successes']}/{row['trials']} | "
                     f"{f(row['spl'], '.3f')} | {f(row['spl_metres'], '.3f')} | {f(row['avg_length'])} | "
                     f"{f(s['turns'])} | {f(s['turns_first10'])} | {f(s['turns_last10'])} | {f(s['reversals'])} | "
                     f"{f(s['double_turns'])} | {f(s.get('excess_turns'))} | {f(s.get('three_for_one'))} | "
                     f"{f(s.get('one_move_apart'))} | {f(s['left'])} / {f(s['right'])} | {f(row['avg_collisions'])} | "
                     f"{f(s.get('repeat_hits'))} | {f(s.get('switches'))} | {f(s.get('turns_after_switch'))} | {f(s.get('turns_off_region'))} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m experiments.dithering", description=__doc__.split("\n\n")[0])
    p.add_argument("--task", required=True)
    p.add_argument("--episodes", required=True, help="a `distnav episodes` file of the task")
    p.add_argument("--run", action="append", required=True, dest="runs", help="a run folder (repeat)")
    p.add_argument("--out", type=Path, required=True, help="the JSON to write")
    p.add_argument("--temperature", type=float, default=1.0, help="`distnav evaluate --temperature`")
    p.add_argument("--after-hit", choices=("any", "turn"), default=None,
                   help="`distnav evaluate --after-hit` [default: each run's own]")
    args = p.parse_args(argv)
    from distnav.errors import DistnavError
    from distnav.runs import this_machine

    try:
        result = study(args.task, args.runs, args.episodes, args.temperature, args.after_hit)
    except DistnavError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    result["machine"] = this_machine()
    text = json.dumps(result, indent=2) + "\n"
    atomic_write(args.out, lambda tmp: tmp.write_text(text))
    table = write_table(args.out, result)
    print(table.read_text() + f"\nwrote {args.out} and {table}")
    return 0


def write_table(out: Path, result: dict) -> Path:
    """The markdown beside the JSON (same name, .md): what it counts, the table, the machine."""
    from distnav.nav.evaluate import acting

    machine = result.get("machine") or {}
    text = (f"# Task {result['task']}: where a success's actions go\n\nGenerated by `python -m experiments.dithering` "
            f"from {out.name}: {result['settings']['trials']} episodes ({result['settings'].get('episodes')}), "
            f"actions {acting(result['settings'])}. Per success: actions, turns (in the first ten actions, in the last ten), reversals "
            "(a turn undone by the next), same-way double turns, the turns beyond what each run of turns on the spot "
            "nets (LLL for R: two; measured since they were recorded, '–' before), runs of three turns one way, runs "
            "of turns one move after the last, left / right turns, hits, the hits right after a hit (the same "
            "forward against the same obstacle); the regional runs' head "
            f"switches, the turns within {SWITCH_WINDOW} actions of one, and the turns a head chose outside its "
            "region.\n\n"
            + render(result) + f"\n{machine.get('cpu', '–')}, {machine.get('cores', '–')} cores.\n")
    path = out.with_suffix(".md")
    atomic_write(path, lambda tmp: tmp.write_text(text))
    return path


if __name__ == "__main__":
    sys.exit(main())
