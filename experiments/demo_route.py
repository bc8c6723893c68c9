"""`make demo`: the regional method beside plain A3C under the sparse reward, on a frame budget.

Runs the same commands a user types, so their output (and progress) is what a user sees: build the
scene and its observation cache, train the distributed regional method until every handoff (each head from
where the route enters its region to its exit, distnav.train.handoffs) crossed in ``stop_window`` validations
in a row — or to the frame cap —, train the A3C baseline on the frames the regional run took, with the same
number of worker processes, build the regional run's embedding database and selector, then evaluate both side
by side (Table II) with the checkpoints their validations kept. Frames, not a clock: the same command gives the
same amount of training on every machine; only the minutes differ.

``python -m experiments.demo_route`` (`make demo-route`) runs this part alone; ``python -m experiments.demo``
(`make demo`) runs it and then the any-goal part (experiments.demo_anygoal) under one progress line: a line
per step, with the minutes so far and an estimate of those left.

Task 2 (hall → long corridor → hall) under the sparse profile (the paper's Eq. 1 reward) is where
the regional method wins clearly (experiments/results/REPORT.md); the regional run moves its
compute to the region still learning (``--rebalance``) and charges a region episode that walks out by a
wrong door the steps it had left (``--leave-region fail-timeout``), as measured in docs/design-notes.md
(2026-12-17, the sparse scaling study; 2026-12-18, ``--leave-region fail-timeout``).

Writes experiments/results/demo.json (DEMO_RESULTS): the settings, the table, the frames and
minutes of each step, and the machine; README's demo paragraph quotes it (tests/test_demo.py keeps
them equal). Environment knobs: DEMO_FRAMES (frames per method), DEMO_TRIALS, DEMO_OUT (run
folders, default runs/demo), DEMO_PROFILE, DEMO_TASK, DEMO_RESULTS, DEMO_RESOLUTION (image side).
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

from distnav.io import atomic_write
from distnav.runs import RunDir, load_checkpoint, read_run_config, this_machine
from distnav.train_config import format_duration
from experiments.commands import distnav


@dataclass(frozen=True)
class DemoSettings:
    """What the demo trains and evaluates (each field has an environment knob, named in :func:`from_env`)."""

    task: str = "2"
    """Task of both runs (DEMO_TASK)."""
    profile: str = "sparse"
    """Training profile of both runs (DEMO_PROFILE): sparse is the paper's Eq. 1 reward."""
    max_frames: int = 1_200_000
    """Frame cap of the regional run (DEMO_FRAMES); it stops earlier once its handoffs are learnt, and the A3C
    baseline then trains the frames it took."""
    stop_handoffs: float | None = 0.9
    """The regional run's ``--stop-handoffs``: it ends once every handoff crossed this share of its validation
    episodes ``stop_window`` times in a row (None: train to the cap)."""
    stop_window: int = 2
    validate_every: int = 50_000
    """Frames between two handoff validations of both runs (``--validate-every``)."""
    algo: str = "ppo"
    """How both runs' workers learn (``--algo``; DEMO_ALGO): the same learner for the regions and the one model.
    PPO: with A3C, seed 1 of this demo had not learnt every handoff at the 1.2M-frame cap (twice); with PPO it had
    at 550,000 frames (docs/design-notes.md, 2026-12-22, handoff validation)."""
    ppo_epochs: int = 1
    """With algo ppo: ``--ppo-epochs`` of both runs. One pass of two minibatches: at 32² seed 1 learnt every
    handoff on about the frames two passes took (704,320; two passes: 452,800 and 702,720 in two runs) at 1.6×
    the frames/s (docs/design-notes.md, 2026-12-23, the demo at 32²)."""
    ppo_minibatches: int = 2
    """With algo ppo: ``--ppo-minibatches`` of both runs."""
    ppo_advantages: str = "none"
    """With algo ppo: ``--ppo-advantages`` of both runs. Normalised over each minibatch, a rollout with no
    reward in it (all the sparse reward's rollouts until a first success) is blown up to unit variance: at 32²
    seed 1's corridor head collapsed to turning on the spot (0 % at 640,000 frames); taken as GAE gives them, it
    learnt every handoff by 400,000 (docs/design-notes.md, 2026-12-23, the demo at 32²)."""
    rebalance: float | None = 0.9
    """The regional run's ``--rebalance`` (the A3C baseline trains one model: nothing to move)."""
    leave_region: str | None = "fail-timeout"
    """The regional run's ``--leave-region`` (the baseline's episodes never leave a region): with the sparse
    profile's 'fail', a goal region's head can learn to walk out at once, which is cheaper than searching."""
    trials: int = 50
    """Whole-route trials per method (DEMO_TRIALS)."""
    seed: int = 1
    """Base seed of both runs (DEMO_SEED)."""
    resolution: int = 32
    """Image side, pixels (DEMO_RESOLUTION): 32², where a frame costs a PPO worker about half what it costs at
    64² (experiments/bench_update.py), so the demo fits its minutes; the reports train at 64²."""
    decoder_resolution: int = 8
    """Side of the previous frame the auxiliary decoder reconstructs (``--decoder-resolution``)."""


def from_env(environ: dict[str, str] | os._Environ = os.environ) -> DemoSettings:
    """The defaults of :class:`DemoSettings`, overridden by DEMO_TASK, DEMO_PROFILE, DEMO_FRAMES, DEMO_TRIALS."""
    if "DEMO_BUDGET" in environ:
        raise SystemExit("demo: DEMO_BUDGET (a clock budget) is gone; set DEMO_FRAMES (frames per method) instead")
    base = DemoSettings()
    return dataclasses.replace(
        base,
        task=environ.get("DEMO_TASK", base.task),
        profile=environ.get("DEMO_PROFILE", base.profile),
        max_frames=int(environ.get("DEMO_FRAMES", base.max_frames)),
        seed=int(environ.get("DEMO_SEED", base.seed)),
        algo=environ.get("DEMO_ALGO", base.algo),
        trials=int(environ.get("DEMO_TRIALS", base.trials)),
        resolution=int(environ.get("DEMO_RESOLUTION", base.resolution)),
    )


def train_args(settings: DemoSettings, method: str, run: Path, frames: int | None = None) -> list[str]:
    """``distnav train`` arguments of one method ('task': regional; 'none': the A3C baseline, on ``frames``)."""
    args = ["train", "--task", settings.task, "--regions", method, "--resolution", str(settings.resolution),
            "--profile", settings.profile, "--max-frames", str(frames or settings.max_frames), "--seed", str(settings.seed),
            "--validate-every", str(settings.validate_every), "--algo", settings.algo, "--out", str(run), "--force"]
    if settings.algo == "ppo":
        args += ["--ppo-epochs", str(settings.ppo_epochs), "--ppo-minibatches", str(settings.ppo_minibatches),
                 "--ppo-advantages", settings.ppo_advantages]
    args += ["--decoder-resolution", str(settings.decoder_resolution)]
    if method != "none" and settings.stop_handoffs is not None:
        args += ["--stop-handoffs", str(settings.stop_handoffs), "--stop-window", str(settings.stop_window)]
    if method != "none" and settings.rebalance is not None:
        args += ["--rebalance", str(settings.rebalance)]
    if method != "none" and settings.leave_region is not None:
        args += ["--leave-region", settings.leave_region]
    return args


def timed(*args: str) -> float:
    """Run ``distnav ARGS`` (experiments.commands.distnav) → its wall-clock seconds."""
    start = time.perf_counter()
    distnav(*args)
    return time.perf_counter() - start


class DemoProgress:
    """The whole demo's progress line, printed as each step starts: its number of all, the time so far and an
    estimate of the time left (each step's estimate: a training's frames at the last training's frames/s —
    :data:`FIRST_GUESS_FPS` before one —, the other steps' :data:`STEP_GUESS_S`)."""

    FIRST_GUESS_FPS = 3_000.0
    """About what the demo's 32² runs train a second on 2 cores (its record's frames over its training seconds)."""
    STEP_GUESS_S = 30.0

    def __init__(self, steps: list[tuple[str, int | None]], clock=time.perf_counter):
        """``steps``: (what it does, the frames it trains or None), in order."""
        self.steps, self.clock, self.started = list(steps), clock, clock()
        self.done, self.fps = 0, self.FIRST_GUESS_FPS

    def run(self, *args: str, frames: int | None = None, label: str | None = None) -> float:
        """Print the line of the next step (``frames``: what it will train, when known now better than at the
        start), run ``distnav ARGS`` → its seconds; a training's frames/s updates the estimates."""
        what, planned = self.steps[self.done]
        frames = frames or planned
        if frames:
            self.steps[self.done] = (what, frames)
        left = sum(f / self.fps if f else self.STEP_GUESS_S for _, f in self.steps[self.done:])
        print(f"\n=== demo step {self.done + 1}/{len(self.steps)} · {format_duration(self.clock() - self.started)} in · "
              f"~{format_duration(left)} left: {label or what}", flush=True)
        seconds = timed(*args)
        if frames:
            self.fps = frames / max(seconds, 1e-9)
        self.done += 1
        return seconds


def run_facts(run: Path) -> dict:
    """What a run folder says of its training: frames, seconds, workers, precision, and the frames of the checkpoint
    evaluation uses (best.pt's, where the handoff validation kept one; else the last)."""
    _, _, config = read_run_config(run)
    folder = RunDir(run)
    counters = load_checkpoint(folder.checkpoint).counters
    kept = load_checkpoint(folder.policy).counters
    return {"frames": int(counters["frames"]), "train_s": round(float(counters["elapsed_s"]), 1),
            "kept_frames": int(kept["frames"]), "workers": len(config["workers"]),
            "precision": config["train"]["precision"]}


def table_rows(table: dict, runs: dict[str, Path], facts: dict[str, dict]) -> list[dict]:
    """One row per method, then the references, from ``distnav evaluate --json``'s output."""
    by_run = {entry["run"]: entry for entry in table["runs"].values()}
    rows = []
    for method, run in runs.items():
        entry = by_run[str(run)]
        rows.append({"method": method, "successes": entry["successes"], "trials": entry["trials"],
                     "spl": entry["spl"], "avg_length": entry["avg_length"],
                     "avg_collisions": entry["avg_collisions"], **facts[method]})
    for name, entry in table["references"].items():
        rows.append({"method": name, "successes": entry["successes"], "trials": entry["trials"],
                     "spl": entry["spl"], "avg_length": entry["avg_length"],
                     "avg_collisions": entry["avg_collisions"]})
    return rows


def fmt(value, spec: str) -> str:
    return "N/A" if value is None else format(value, spec)


def render(record: dict) -> str:
    """The demo's table, as printed at the end (markdown)."""
    lines = [f"| Task {record['settings']['task']}, {record['settings']['profile']} | crossed | SPL | "
             "average length | hits | frames | training min |", "|---|---|---|---|---|---|---|"]
    for row in record["table"]:
        train_min = fmt(row["train_s"] / 60 if "train_s" in row else None, ".1f")
        lines.append(f"| {row['method']} | {row['successes']}/{row['trials']} | {row['spl']:.3f} | "
                     f"{fmt(row['avg_length'], '.1f')} | {fmt(row['avg_collisions'], '.1f')} | "
                     f"{fmt(row.get('frames'), ',')} | {train_min} |")
    lines.append("\n" + machine_line(record))
    return "\n".join(lines)


def machine_line(record: dict) -> str:
    """A demo record's machine, precision and minutes, as its table's last line."""
    machine = record["machine"]
    return f"{machine['cpu']}, {machine['cores']} cores, {record['precision']}; {record['minutes']:.1f} min in all"


ROUTE_STEPS = ["build the scene and its observation cache", "train the regional method (until its handoffs are learnt)",
               "train the A3C baseline on the regional run's frames", "build the regional run's database and selector",
               "evaluate both from the task's start"]


RESULTS = "experiments/results/demo.json"
"""Where the route part's record goes (DEMO_RESULTS overrides it)."""


def planned_steps(settings: DemoSettings) -> list[tuple[str, int | None]]:
    """The route part's steps for :class:`DemoProgress` (what each does, the frames it trains)."""
    return [(what, settings.max_frames if i in (1, 2) else None) for i, what in enumerate(ROUTE_STEPS)]


def run_route(settings: DemoSettings, out: Path, results: Path, progress: DemoProgress) -> int:
    """The route part: train, compare, write ``results``; → the exit status."""
    started = time.perf_counter()
    runs = {"regional": out / "regional", "a3c": out / "a3c"}
    seconds: dict[str, float] = {}
    try:
        seconds["scene"] = progress.run("scene", "build", "--task", settings.task, "--resolution",
                                        str(settings.resolution), "--out", str(out / "scene"))
        seconds["train_regional"] = progress.run(*train_args(settings, "task", runs["regional"]))
        frames = run_facts(runs["regional"])["frames"]  # the baseline gets what the regional run took
        seconds["train_a3c"] = progress.run(*train_args(settings, "none", runs["a3c"], frames), frames=frames)
        # The A3C baseline acts with its one model: no selector to fit.
        seconds["build_db"] = progress.run("build-db", "--run", str(runs["regional"]))
        seconds["evaluate"] = progress.run(
            "evaluate", "--task", settings.task, "--run", str(runs["regional"]), "--run", str(runs["a3c"]),
            "--trials", str(settings.trials), "--json", str(out / "table.json"),
            "--plot", str(out / "trajectories.png"))
    except subprocess.CalledProcessError as err:
        print(f"demo: a step failed with exit status {err.returncode}", file=sys.stderr)
        return err.returncode
    facts = {method: run_facts(run) for method, run in runs.items()}
    table = json.loads((out / "table.json").read_text())
    record = write_record(results, settings, {"table": table_rows(table, runs, facts)}, seconds, started,
                          facts["regional"]["precision"], table["settings"], render)
    print(f"\nroute part finished in {record['minutes']:.1f} min; wrote {results}; run folders in {out}/")
    return 0


def main() -> int:
    """`make demo-route`: the route part alone."""
    settings = from_env()
    out = Path(os.environ.get("DEMO_OUT", "runs/demo"))
    results = Path(os.environ.get("DEMO_RESULTS", RESULTS))
    return run_route(settings, out, results, DemoProgress(planned_steps(settings)))


def write_record(results: Path, settings, body: dict, seconds: dict[str, float], started: float, precision: str,
                 evaluation: dict, render) -> dict:
    """Write a demo's record (its settings, ``body``, the seconds of each step, the minutes since ``started``,
    the machine, the evaluation's settings) to ``results``, atomically, and print ``render(record)`` → the record."""
    record = {
        "settings": dataclasses.asdict(settings),
        **body,
        "seconds": {step: round(s, 1) for step, s in seconds.items()},
        "minutes": round((time.perf_counter() - started) / 60, 1),
        "precision": precision,
        "machine": this_machine(),
        "evaluation": evaluation,
    }
    text = json.dumps(record, indent=2) + "\n"
    atomic_write(results, lambda tmp: tmp.write_text(text))
    print("\n" + render(record))
    return record


if __name__ == "__main__":
    sys.exit(main())
