"""The report's load layer: what the reports are made of, read through distnav's own readers.

- the evaluation JSON files (``distnav evaluate --json``, ``distnav curve --json``) and the other files the
  studies write beside them (commands.txt, regions.json);
- each evaluated run's *facts* (:func:`run_facts`): read from its folder through :mod:`distnav.runs`
  where the folder is on this machine, else from ``run_facts.json``, the cache beside the JSON that keeps
  them for a machine without the runs (runs/ is not committed). Writing that cache is a step of its own
  (:func:`save_facts`), which the report stage takes before rendering.

Nothing here decides a claim or formats a line: that is :mod:`experiments.report.claims` and
:mod:`experiments.report.render`.
"""

from __future__ import annotations

import json
import platform
import shlex
import subprocess
from dataclasses import dataclass, field
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from distnav.config import load_task
from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.nav.selector.files import load_selector
from distnav.runs import RunDir, this_machine
from distnav.train.plot import read_episodes
from distnav.train.runlog import ROLLING
from experiments.matrix import results_json

THRESHOLDS = (0.5, 0.8)
"""Rolling success rates whose first episode (and minute) the facts keep per region: 'episodes to 50 % / 80 %'."""
FACTS_NAME = "run_facts.json"
"""Beside the JSON: each run's facts as last read from its folder, so a report regenerated on a machine
without the runs (runs/ is not committed) keeps its training tables."""
WINDOW_BEFORE_RECORDED = 50
"""The rolling window (episodes) of the facts saved before the facts recorded their ``window``: the report's
own window until it took distnav's (:data:`distnav.train.runlog.ROLLING`). Their episodes are gone with their
folders, so their numbers stay as measured, and the report says which window they used."""
REGION_KEYED = ("episodes", "head_frames", "to", "final_success", "minutes_to")
"""The facts that hold one entry per region."""


# -------------------------------------------------------------------------------------------- the machine
def machine() -> str:
    """The machine this report is generated on, in words."""
    m = this_machine()
    memory = f", {m['memory_gib']} GiB RAM" if m["memory_gib"] else ""
    engines = "bf16 matrix engines" if m["bf16_engines"] else "no bf16 matrix engines"
    return (f"{m['cpu']}, {m['cores']} cores{memory}, {engines}, no GPU used; Python {platform.python_version()}, "
            f"torch {torch.__version__}, {platform.system()} {platform.release()}")


def commit() -> str:
    """The commit the report is generated on, and whether tracked files differ from it."""
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=False).stdout.strip()

    head = git("rev-parse", "--short=12", "HEAD") or "unknown"
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return head + (" (with uncommitted changes)" if dirty else "")


# -------------------------------------------------------------------------------------------- result files
def read_json(path: Path) -> dict | None:
    """A results JSON file (None: not there)."""
    return json.loads(Path(path).read_text()) if Path(path).is_file() else None


def read_results(results: Path, task: str, starts: str = "task") -> dict | None:
    """RESULTS/task<N>.json (``starts``: 'task'), task<N>-random.json ('random') or task<N>-curve.json
    ('curve'); None where that evaluation has not run."""
    return read_json(results_json(Path(results), task, starts))


def commands_of(results: Path, task: str) -> list[str]:
    """The commands that produced ``task``'s runs (RESULTS/commands.txt, as experiments.reproduce records them), in order."""
    path = Path(results) / "commands.txt"
    lines = path.read_text().splitlines() if path.is_file() else []
    return [line.split(": ", 1)[1] for line in lines if line.startswith(f"task{task}: ")]


def variant_options(commands: list[str], variant: str) -> list[str]:
    """The `distnav train` options (``--train-extra``) of the last recorded command that trained ``variant``'s runs."""
    options: list[str] = []
    for command in commands:
        words = shlex.split(command)
        if "--variant" in words and words[words.index("--variant") + 1] == variant and "--train-extra" in words:
            options = shlex.split(words[words.index("--train-extra") + 1])
    return options


def task_regions(task: str) -> list[str]:
    """The names of ``task``'s own regions, in its order ([] where it cannot be loaded)."""
    try:
        return [region.name for region in load_task(task).regions or []]
    except DistnavError:
        return []


# -------------------------------------------------------------------------------------------- one run's facts
def episodes_to(success: np.ndarray, threshold: float, window: int = ROLLING) -> int | None:
    """First episode (1-based) whose rolling success over the last ``window`` episodes reaches ``threshold``."""
    if len(success) < window:
        return None
    sums = np.convolve(success.astype(float), np.ones(window), mode="valid") / window
    hit = np.flatnonzero(sums >= threshold)
    return int(hit[0] + window) if len(hit) else None


def milestones(curves: dict[str, dict[str, np.ndarray]], window: int = ROLLING) -> dict:
    """What the facts keep of a run's episodes (its episodes.csv is gone with its folder): per region, the
    episodes and minutes to each of :data:`THRESHOLDS` rolling success over ``window`` episodes (None: not
    reached), and the rolling success over its last ``window`` episodes."""
    out: dict = {"to": {}, "minutes_to": {}, "final_success": {}, "window": window}
    for region, c in curves.items():
        out["to"][region] = [episodes_to(c["success"], t, window) for t in THRESHOLDS]
        out["minutes_to"][region] = [None if e is None or not np.isfinite(c["wall_time"][e - 1])
                                     else float(c["wall_time"][e - 1]) / 60 for e in out["to"][region]]
        out["final_success"][region] = float(c["success"][-window:].mean())
    return out


def run_facts(run: Path) -> dict:
    """Frames, time, episodes per region, seeds, budget, machines, selector and the rolling-success milestones
    of one run directory, read through distnav.runs. An unreadable episodes.csv is kept as ``episodes_error``
    (the file and what is wrong), never as 'not reached'."""
    folder = RunDir(run)
    cfg, _, saved = folder.read_config()
    ckpt = folder.read_checkpoint()
    facts = {
        "frames": int(ckpt.counters["frames"]),
        "elapsed_s": float(ckpt.counters.get("elapsed_s", 0.0)),
        "episodes": dict(zip(ckpt.models.region_names, map(int, ckpt.counters["episodes"]))),
        "head_frames": dict(zip(ckpt.models.region_names, map(int, ckpt.counters.get("head_frames", [])))),
        "seed": int(cfg.seed),
        "worker_seeds": [w["seed"] for w in saved.get("workers", [])],
        "budget": cfg.time_budget,
        "max_frames": cfg.max_frames,
        "precision": cfg.precision,
        "machines": saved.get("machines"),
        "resolution": int(saved["task"]["agent"]["resolution"]),
        "workers": len(saved.get("workers", [])),
        "rebalance": cfg.rebalance,
        "rebalance_home_every": cfg.rebalance_home_every,
        "status": ckpt.status,
        "selector": None,
    }
    try:
        facts.update(milestones(read_episodes(folder.root)))
    except DistnavError as err:  # missing or damaged: it names the file (and line); never 'not reached'
        facts.update(to={}, minutes_to={}, final_success={}, window=ROLLING, episodes_error=str(err))
    if folder.selector.is_file():
        report = load_selector(folder.selector).report or {}
        best, scores = report.get("best"), report.get("scores", {})
        facts["selector"] = {"kind": best, "held_out": scores.get(best, {}).get("accuracy"),
                             "all": {k: v.get("accuracy") for k, v in scores.items()}}
    return facts


def in_region_order(facts: dict, order: list[str]) -> dict:
    """Saved facts (FACTS_NAME keeps its keys sorted) with their per-region entries in the task's region
    ``order`` again; names the task lacks (a variant's own regions) follow, as they were."""
    rank = {name: k for k, name in enumerate(order)}
    return {**facts, **{key: dict(sorted(facts[key].items(), key=lambda item: rank.get(item[0], len(rank))))
                        for key in REGION_KEYED if isinstance(facts.get(key), dict)}}


@dataclass
class KnownFacts:
    """The facts of a results JSON's runs, and where each came from."""

    by_name: dict[str, dict] = field(default_factory=dict)
    """JSON run name → facts (a run with neither a folder here nor saved facts is absent)."""
    read: dict[str, dict] = field(default_factory=dict)
    """Run folder → the facts read from it this time: what :func:`save_facts` caches."""


def read_facts(results: Path, runs: dict, order: Sequence[str] = ()) -> KnownFacts:
    """The facts of every run of ``runs`` (a results JSON's rows): read from its folder where it has a
    checkpoint, else the ones saved in RESULTS/FACTS_NAME, their regions in ``order`` (the task's) and their
    ``window`` said (:data:`WINDOW_BEFORE_RECORDED` where they predate it). Writes nothing."""
    saved = read_json(Path(results) / FACTS_NAME) or {}
    known = KnownFacts()
    for name, entry in runs.items():
        run = RunDir(entry["run"])
        if run.is_trained():
            known.read[entry["run"]] = known.by_name[name] = run_facts(run.root)
        elif entry["run"] in saved:
            known.by_name[name] = {"window": WINDOW_BEFORE_RECORDED, **in_region_order(saved[entry["run"]], list(order))}
    return known


def save_facts(results: Path, read: dict[str, dict]) -> Path | None:
    """Merge the facts just ``read`` from run folders (:attr:`KnownFacts.read`) into RESULTS/FACTS_NAME, written
    (atomically) only where it changes; → its path, None where there was nothing to keep."""
    path = Path(results) / FACTS_NAME
    saved = read_json(path) or {}
    saved.update(read)
    if not saved:
        return None
    text = json.dumps(saved, indent=1, sort_keys=True) + "\n"
    if not path.is_file() or path.read_text() != text:
        atomic_write(path, lambda tmp: tmp.write_text(text))
    return path


def budget_record(entry: dict, facts: dict | None) -> dict | None:
    """A run's training budget from its own record: the evaluation row's ``budget`` (`distnav evaluate` writes
    :meth:`distnav.runs.RunDir.budget` there), else its facts' (``time_budget`` / ``max_frames``); None: neither
    records it (a row evaluated before the evaluation stored budgets, whose folder and facts are gone)."""
    if isinstance(entry.get("budget"), dict):
        return entry["budget"]
    if facts is None or ("budget" not in facts and "max_frames" not in facts):
        return None
    return {"time_budget": facts.get("budget"), "max_frames": facts.get("max_frames")}
