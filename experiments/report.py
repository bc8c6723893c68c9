"""experiments/results/REPORT.md, generated from what `make reproduce` left: the evaluation JSON files
(``task<N>.json`` from the task's start and ``task<N>-random.json`` from random starts, written by
``distnav evaluate --json``), each run's checkpoint counters,
config.yaml, episodes.csv and selector.pt. Nothing in the report is typed by hand except the
optional ``notes.md`` beside it, which is included verbatim under its own heading.
"""

from __future__ import annotations

import datetime
import json
import os
import platform
import subprocess
from pathlib import Path

import numpy as np

import torch
import yaml

from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.runs import load_checkpoint
from distnav.train.plot import plot_runs, read_episodes
from experiments.matrix import results_json, run_parts

ROLLING = 50
"""Window (episodes) of the rolling success rate that 'episodes to 50 % / 80 %' is read from."""
THRESHOLDS = (0.5, 0.8)


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    memory = ""
    try:
        kib = int(Path("/proc/meminfo").read_text().split()[1])
        memory = f", {kib / 2**20:.0f} GiB RAM"
    except (OSError, ValueError, IndexError):
        pass
    return (f"{cpu}, {os.cpu_count()} cores{memory}, no GPU used; Python {platform.python_version()}, "
            f"torch {torch.__version__}, {platform.system()} {platform.release()}")


def commit() -> str:
    def git(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=False).stdout.strip()

    head = git("rev-parse", "--short=12", "HEAD") or "unknown"
    dirty = git("status", "--porcelain", "--untracked-files=no")
    return head + (" (with uncommitted changes)" if dirty else "")


def episodes_to(success: np.ndarray, threshold: float, window: int = ROLLING) -> int | None:
    """First episode (1-based) whose rolling success over the last ``window`` episodes reaches ``threshold``."""
    if len(success) < window:
        return None
    sums = np.convolve(success.astype(float), np.ones(window), mode="valid") / window
    hit = np.flatnonzero(sums >= threshold)
    return int(hit[0] + window) if len(hit) else None


FACTS_NAME = "run_facts.json"
"""Beside the JSON: each run's facts as last read from its folder, so a report regenerated on a machine
without the runs (runs/ is not committed) keeps its training tables."""


def known_facts(results: Path, runs: dict) -> dict[str, dict]:
    """The facts of every evaluated run: read from its folder where it exists (and saved to FACTS_NAME),
    else the saved ones. → {JSON run name: facts}."""
    path = Path(results) / FACTS_NAME
    saved = json.loads(path.read_text()) if path.is_file() else {}
    facts = {}
    for name, entry in runs.items():
        run = Path(entry["run"])
        if (run / "checkpoint.pt").is_file():
            saved[str(run)] = run_facts(run)
        if str(run) in saved:
            facts[name] = saved[str(run)]
    text = json.dumps(saved, indent=1, sort_keys=True) + "\n"
    if not path.is_file() or path.read_text() != text:
        atomic_write(path, lambda tmp: tmp.write_text(text))
    return facts


def run_facts(run: Path) -> dict:
    """Frames, time, episodes per region, seeds, budget, selector of one run directory."""
    config = yaml.safe_load((run / "config.yaml").read_text())
    ckpt = load_checkpoint(run / "checkpoint.pt")
    train = config["train"]
    facts = {
        "frames": int(ckpt.counters["frames"]),
        "elapsed_s": float(ckpt.counters.get("elapsed_s", 0.0)),
        "episodes": dict(zip(ckpt.models.region_names, map(int, ckpt.counters["episodes"]))),
        "seed": int(train["seed"]),
        "worker_seeds": [w["seed"] for w in config.get("workers", [])],
        "budget": train.get("time_budget"),
        "precision": train.get("precision", "fp32"),
        "resolution": int(config["task"]["agent"]["resolution"]),
        "workers": len(config.get("workers", [])),
        "status": ckpt.status,
        "to": {},
        "selector": None,
    }
    try:
        curves = read_episodes(run)
    except Exception:
        curves = {}
    for region, c in curves.items():
        facts["to"][region] = [episodes_to(c["success"], t) for t in THRESHOLDS]
    selector = run / "selector.pt"
    if selector.is_file():
        payload = torch.load(selector, map_location="cpu", weights_only=True)
        rep = payload.get("report", {})
        best = rep.get("best")
        facts["selector"] = {"kind": best, "held_out": rep.get("scores", {}).get(best, {}).get("accuracy"),
                             "all": {k: v.get("accuracy") for k, v in rep.get("scores", {}).items()}}
    return facts


def _pct(value) -> str:
    return "N/A" if value is None else f"{100 * value:.0f}%"


def _num(value, spec: str) -> str:
    return "N/A" if value is None else format(value, spec)


def _spread(values: list[float | None], spec: str, scale: float = 1.0) -> str:
    vals = [v * scale for v in values if v is not None]
    if not vals:
        return "N/A"
    if len(vals) == 1:
        return format(vals[0], spec)
    return f"{format(float(np.mean(vals)), spec)} ({format(min(vals), spec)}–{format(max(vals), spec)})"


def table_ii(data: dict, parts: dict, title: str, intro: str = "") -> list[str]:
    """Table II with every run as the evaluation printed it, the reference rows, and the mean over seeds."""
    runs = data["runs"]
    lines = [title, "", *([intro, ""] if intro else []),
             "| profile | run | Success rate | Average hitting times | Average length | SPL | Distance left | Selector accuracy |",
             "|---|---|---|---|---|---|---|---|"]

    def cells(e: dict) -> str:
        return (f"{e['successes']}/{e['trials']} | {_num(e['avg_collisions'], '.2f')} | {_num(e['avg_length'], '.1f')} | "
                f"{_num(e['spl'], '.3f')} | {_num(e['final_distance'], '.1f')} | {_pct(e['selector_accuracy'])}")

    for name, e in runs.items():
        lines.append(f"| {parts[name][0]} | {Path(e['run']).name} | {cells(e)} |")
    for name, e in data["references"].items():
        lines.append(f"| reference | *{name}* | {cells(e)} |")
    lines += ["", "Hitting times (collisions) and length are averaged over successful trials only; distance left "
              "is the geodesic distance to the goal, in actions, where the trials stopped.", ""]

    groups: dict[tuple[str, str], list[dict]] = {}
    for name, e in runs.items():
        groups.setdefault(parts[name][:2], []).append(e)
    if any(len(g) > 1 for g in groups.values()):
        lines += ["Mean over seeds (min–max):", "",
                  "| profile | method | seeds | Success rate | SPL | Average length | Selector accuracy |",
                  "|---|---|---|---|---|---|---|"]
        for (profile, method), entries in groups.items():
            lines.append(
                f"| {profile} | {method} | {len(entries)} | {_spread([e['success_rate'] for e in entries], '.0f', 100)}% | "
                f"{_spread([e['spl'] for e in entries], '.3f')} | {_spread([e['avg_length'] for e in entries], '.0f')} | "
                f"{_spread([e['selector_accuracy'] for e in entries], '.0f', 100)}"
                f"{'%' if any(e['selector_accuracy'] is not None for e in entries) else ''} |")
        lines.append("")
    return lines


def task_section(task: str, data: dict, results: Path) -> list[str]:
    settings = data["settings"]
    runs = data["runs"]
    facts = known_facts(results, runs)
    lines = [f"## Task {task}", ""]
    budgets = sorted({f["budget"] for f in facts.values() if f["budget"]})
    resolutions = sorted({f["resolution"] for f in facts.values()})
    workers = sorted({f["workers"] for f in facts.values()})
    parts = {name: run_parts(e["run"]) for name, e in runs.items()}  # (profile, method, seed) of each run
    seeds = sorted({seed for _, _, seed in parts.values()})
    lines.append(f"Budget {', '.join(budgets)} of wall-clock training per run, {', '.join(map(str, workers))} worker "
                 f"processes per run, {', '.join(f'{r}²' for r in resolutions)} images; "
                 f"{settings['trials']} trials per run from the task's start, at most {settings['max_steps']} actions, "
                 f"actions sampled (evaluation seed {settings['seed']}); "
                 + (f"a regional run acts with the majority of its selector's last {settings['smooth_k']} answers."
                    if settings.get("smooth_k", 1) > 1 else "a regional run acts with its selector's answer for each frame."))
    lines.append("")
    commands = results / "commands.txt"
    ran = [line.split(": ", 1)[1] for line in (commands.read_text().splitlines() if commands.is_file() else [])
           if line.startswith(f"task{task}: ")]
    if ran:
        lines += ["The commands that produced these runs and numbers, in order (each skips what is done):", "",
                  "```", *ran, "```", ""]
    if len(budgets) > 1:
        lines += [f"The runs have different budgets ({', '.join(budgets)}; per run in the training table): the "
                  "commands above, in order, are the way to the same runs.", ""]
    else:
        lines += [f"In one command: `python -m experiments.reproduce --tasks {task} "
                  f"--budget {budgets[0] if budgets else '8m'} --resolution {resolutions[0] if resolutions else 64} "
                  f"--{'seeds' if task == '1' else 'task2-seeds'} {len(seeds)} --trials {settings['trials']}` "
                  "(it trains every configuration with as many seeds as the most-seeded one above).", ""]

    lines += table_ii(data, parts, "### Table II (every run)")
    random_path = results_json(results, task, "random")
    if random_path.is_file():
        random_data = json.loads(random_path.read_text())
        random_parts = {name: run_parts(e["run"]) for name, e in random_data["runs"].items()}
        lines += table_ii(
            random_data, random_parts, "### Table II from random starts",
            f"{random_data['settings']['trials']} trials per run from random starts anywhere in the task (poses "
            "that can reach the goal, drawn from the evaluation seed: the same starts for every run), at most "
            f"{random_data['settings']['max_steps']} actions. The regional heads are trained from random starts "
            "in their regions (a quarter at the region's entry in the shaped profile); the A3C baseline from "
            "random starts in the whole task (a quarter at the task's start).")

    # ---- training: frames, episodes, episodes to 50 % / 80 %
    lines += ["### Training", "",
              f"Episodes to reach 50 % / 80 % rolling success (window {ROLLING} episodes of that region; "
              "random starts in the region, or in the whole task for A3C); '–' = not reached within the budget.", "",
              "| profile | run | seed | budget | frames | frames/s | region: episodes (to 50 % / 80 %) | selector (held-out acc.) |",
              "|---|---|---|---|---|---|---|---|"]
    for name, f in facts.items():
        regions = "; ".join(
            f"{r}: {n:,} ({_num(f['to'].get(r, [None, None])[0], ',d').replace('N/A', '–')} / "
            f"{_num(f['to'].get(r, [None, None])[1], ',d').replace('N/A', '–')})"
            for r, n in f["episodes"].items())
        sel = "–"
        if f["selector"]:
            alls = ", ".join(f"{k} {_pct(v)}" for k, v in f["selector"]["all"].items())
            sel = f"{f['selector']['kind']} ({alls})"
        fps = f["frames"] / max(f["elapsed_s"], 1e-9)
        lines.append(f"| {parts[name][0]} | {Path(runs[name]['run']).name} | {f['seed']} | {f['budget'] or '–'} | "
                     f"{f['frames']:,} | {fps:,.0f} | {regions} | {sel} |")
    lines.append("")

    # ---- the auxiliary task: episodes to 50 % / 80 %, with and without, mean over seeds
    aux_rows = []
    profiles = sorted({profile for profile, _, _ in parts.values()})
    for profile in profiles:
        by_method: dict[str, list[dict]] = {}
        for name, f in facts.items():
            p, method, _ = parts[name]
            if p == profile and method in ("regional", "regional-noaux"):
                by_method.setdefault(method, []).append(f)
        if len(by_method) < 2:
            continue
        regions = list(next(iter(by_method.values()))[0]["episodes"])
        for region in regions:
            cells = []
            for method in ("regional", "regional-noaux"):
                for k in range(len(THRESHOLDS)):
                    got = [f["to"].get(region, [None, None])[k] for f in by_method[method]]
                    reached = [g for g in got if g is not None]
                    text = f"{np.mean(reached):,.0f}" if reached else "–"
                    cells.append(f"{text} ({len(reached)}/{len(got)})")
            aux_rows.append(f"| {profile} | {region} | " + " | ".join(cells) + " |")
    if aux_rows:
        lines += ["### The auxiliary task: episodes to 50 % / 80 % rolling success", "",
                  "Mean over the seeds that reached it (how many did, of how many).", "",
                  "| profile | region | with aux: 50 % | with aux: 80 % | without: 50 % | without: 80 % |",
                  "|---|---|---|---|---|---|", *aux_rows, ""]

    # ---- Fig. 11–12: with vs without the auxiliary task, per profile
    lines += ["### Training curves with and without the auxiliary task (Fig. 11–12)", ""]
    for profile in profiles:
        pairs = [Path(e["run"]) for name, e in runs.items()
                 if parts[name][0] == profile and parts[name][1].startswith("regional")]
        pairs = sorted(p for p in pairs if (p / "episodes.csv").is_file())
        if not pairs:
            continue
        figure = results / f"task{task}_{profile}_aux.png"
        try:
            plot_runs(pairs, figure, [p.name for p in pairs], smooth=ROLLING, dpi=70)
        except DistnavError as err:  # e.g. no finished episode yet
            lines += [f"*{profile} profile*: no figure ({err}).", ""]
            continue
        lines += [f"![task {task}, {profile} profile: episode length and total reward per region]({figure.name})", "",
                  f"*{profile} profile*: episode length and total reward against episodes, one row per region, "
                  f"rolling mean over {ROLLING} episodes.", ""]
    return lines


def precision_section(data: dict, results: Path) -> list[str]:
    """bf16 against fp32 (`python -m experiments.precision`): Table II of each run, and what each run got from
    its budget (frames, frames/s), from the evaluation JSON and the run folders it names."""
    runs = data["runs"]
    parts = {name: run_parts(e["run"]) for name, e in runs.items()}
    lines = ["## bf16 against fp32 on Task 1", "",
             "The regional method, shaped profile, trained at equal wall clock in fp32 and in bf16 (autocast, "
             "fp32 weights and optimizer) at 64², and in bf16 at the paper's 256²; "
             f"{data['settings']['trials']} trials from the task's start, actions sampled, vote of "
             f"{data['settings'].get('smooth_k', 1)}. The profile column names the precision and resolution.", ""]
    lines += table_ii(data, parts, "### Table II, bf16 and fp32")
    lines += ["### What each run got from its budget", "",
              "| run | precision | resolution | budget | trained | frames | frames/s |", "|---|---|---|---|---|---|---|"]
    for name, f in known_facts(results, runs).items():
        run = Path(runs[name]["run"])
        lines.append(f"| {parts[name][0]}/{run.name} | {f['precision']} | {f['resolution']}² | {f['budget'] or '–'} | "
                     f"{f['elapsed_s'] / 60:.1f} min | {f['frames']:,} | {f['frames'] / max(f['elapsed_s'], 1e-9):,.0f} |")
    return lines + [""]


def write_precision_report(results: Path) -> Path:
    """``results``/precision/REPORT.md from ``precision/task1.json`` (`python -m experiments.precision`)."""
    folder = Path(results) / "precision"
    data = json.loads(results_json(folder, "1").read_text())
    lines = ["# distnav: bf16 against fp32", "",
             f"Generated by `python -m experiments.precision` on {datetime.date.today().isoformat()}, commit "
             f"{commit()}.", "", f"Machine: {machine()}.", "", *precision_section(data, folder)]
    out = folder / "REPORT.md"
    text = "\n".join(lines).rstrip() + "\n"
    atomic_write(out, lambda tmp: tmp.write_text(text))
    return out


def write_report(args) -> Path:
    """Write ``args.results``/REPORT.md from the task JSON files there; → its path."""
    results = Path(args.results)
    results.mkdir(parents=True, exist_ok=True)
    lines = ["# distnav: the paper's Table II and Fig. 11–12 on a CPU", "",
             f"Generated by `python -m experiments.reproduce` (`make reproduce`) on "
             f"{datetime.date.today().isoformat()}, commit {commit()}.", "",
             f"Machine: {machine()}.", "",
             "Methods: *regional* = the distributed method (one A3C model per region, shared encoder, Hogwild, "
             "previous-frame auxiliary task); *regional-noaux* = the same without the auxiliary decoder; *a3c* = "
             "plain A3C over the whole task (one model, random starts, same number of workers and time). "
             "Profiles: *paper* = the paper's setting (Eq. 1 reward, lr 1e-3, random starts, heads see image and "
             "goal) and selectors on the embeddings; *shaped* = adds the geodesic-progress reward, ends a region "
             "episode that leaves by a wrong door, lr 3e-4, starts a quarter of the episodes at the region's entry "
             "(the task's start for A3C), gives the heads the last action, and lets the fine-tuned CNN selector "
             "compete (README, 'Profiles'); *sparse* = *shaped* without the progress reward (Eq. 1's reward). "
             "Seeds: worker k of a run uses the run's seed + k.", ""]
    found = False
    for task in ("1", "2"):
        path = results_json(results, task)
        if not path.is_file():
            continue
        found = True
        lines += task_section(task, json.loads(path.read_text()), results)
    if not found:
        lines += ["No results yet: run `make reproduce`.", ""]
    if results_json(results / "precision", "1").is_file():
        lines += ["## Precision: bf16 against fp32", "",
                  "bf16 against fp32 on Task 1, and Task 1 at the paper's 256²: [precision/REPORT.md](precision/REPORT.md) "
                  "(`python -m experiments.precision`).", ""]
    notes = results / "notes.md"
    if notes.is_file():
        lines += ["## Notes (written by hand, after reading the numbers above)", "", notes.read_text().strip(), ""]
    out = results / "REPORT.md"
    text = "\n".join(lines).rstrip() + "\n"
    atomic_write(out, lambda tmp: tmp.write_text(text))
    return out
