"""experiments/results/REPORT.md, generated from what `make reproduce` left: the evaluation JSON files
(``task<N>.json`` from the task's start and ``task<N>-random.json`` from random starts, written by
``distnav evaluate --json``), each run's checkpoint counters,
config.yaml, episodes.csv and selector.pt. Nothing in the report is typed by hand except the
optional ``notes.md`` beside it, which is included verbatim under its own heading.
"""

from __future__ import annotations

import datetime
import json
import platform
import subprocess
from pathlib import Path

import numpy as np

import torch
import yaml

from distnav.config import load_task
from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.runs import load_checkpoint, this_machine
from distnav.train.plot import plot_runs, read_episodes
from experiments.matrix import METHODS, PROFILE_ORDER, results_json, run_parts, trajectories_png

ROLLING = 50
"""Window (episodes) of the rolling success rate that 'episodes to 50 % / 80 %' is read from."""
THRESHOLDS = (0.5, 0.8)
PAPER_EPISODES = 1200
"""The x-axis of the paper's Fig. 11–12 (episodes): ours is cut there unless every run converged sooner."""
PAPER_TABLE_III = {"successes": 76, "trials": 100, "avg_collisions": 299.03, "avg_length": 567.53}
"""The paper's Table III ('Ours', real environment, Sec. V-C), quoted beside ours."""
MARGIN = 10
"""Points of whole-route success by which one method must lead, with the seeds' ranges apart, to 'beat' another."""


def machine() -> str:
    """The machine this report is generated on, in words."""
    m = this_machine()
    memory = f", {m['memory_gib']} GiB RAM" if m["memory_gib"] else ""
    engines = "bf16 matrix engines" if m["bf16_engines"] else "no bf16 matrix engines"
    return (f"{m['cpu']}, {m['cores']} cores{memory}, {engines}, no GPU used; Python {platform.python_version()}, "
            f"torch {torch.__version__}, {platform.system()} {platform.release()}")


def trained_on(facts: dict, unrecorded: str = "–") -> str:
    """The CPUs a run trained on (config.yaml's ``machines``, in order); ``unrecorded`` where it has none."""
    return " → ".join(m["cpu"] for m in facts.get("machines") or []) or unrecorded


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


def in_region_order(facts: dict, order: list[str]) -> dict:
    """Saved facts (FACTS_NAME keeps its keys sorted) with their per-region entries in the task's region
    ``order`` again; names the task lacks (a variant's own regions) follow, as they were."""
    rank = {name: k for k, name in enumerate(order)}
    return {**facts, **{key: dict(sorted(facts[key].items(), key=lambda item: rank.get(item[0], len(rank))))
                        for key in ("episodes", "head_frames", "to", "final_success", "minutes_to")
                        if isinstance(facts.get(key), dict)}}


def known_facts(results: Path, runs: dict, order: list[str] = ()) -> dict[str, dict]:
    """The facts of every evaluated run: read from its folder where it exists (and saved to FACTS_NAME),
    else the saved ones, their regions in ``order`` (the task's). → {JSON run name: facts}."""
    path = Path(results) / FACTS_NAME
    saved = json.loads(path.read_text()) if path.is_file() else {}
    facts = {}
    for name, entry in runs.items():
        run = Path(entry["run"])
        if (run / "checkpoint.pt").is_file():
            saved[str(run)] = facts[name] = run_facts(run)
        elif str(run) in saved:
            facts[name] = in_region_order(saved[str(run)], list(order))
    text = json.dumps(saved, indent=1, sort_keys=True) + "\n"
    if saved and (not path.is_file() or path.read_text() != text):
        atomic_write(path, lambda tmp: tmp.write_text(text))
    return facts


def task_regions(task: str) -> list[str]:
    """The names of ``task``'s own regions, in its order ([] where it cannot be loaded)."""
    try:
        return [region.name for region in load_task(task).regions or []]
    except DistnavError:
        return []


def run_facts(run: Path) -> dict:
    """Frames, time, episodes per region, seeds, budget, selector of one run directory."""
    config = yaml.safe_load((run / "config.yaml").read_text())
    ckpt = load_checkpoint(run / "checkpoint.pt")
    train = config["train"]
    facts = {
        "frames": int(ckpt.counters["frames"]),
        "elapsed_s": float(ckpt.counters.get("elapsed_s", 0.0)),
        "episodes": dict(zip(ckpt.models.region_names, map(int, ckpt.counters["episodes"]))),
        "head_frames": dict(zip(ckpt.models.region_names, map(int, ckpt.counters.get("head_frames", [])))),
        "seed": int(train["seed"]),
        "worker_seeds": [w["seed"] for w in config.get("workers", [])],
        "budget": train.get("time_budget"),
        "precision": train.get("precision", "fp32"),
        "machines": config.get("machines"),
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
    facts["minutes_to"], facts["final_success"] = {}, {}
    for region, c in curves.items():
        facts["to"][region] = [episodes_to(c["success"], t) for t in THRESHOLDS]
        facts["minutes_to"][region] = [None if e is None or not np.isfinite(c["wall_time"][e - 1])
                                       else float(c["wall_time"][e - 1]) / 60 for e in facts["to"][region]]
        facts["final_success"][region] = float(c["success"][-ROLLING:].mean())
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


def profile_key(profile: str) -> tuple:
    """Sort key of a run's profile column: the matrix's profiles in make reproduce's order, each before its variants."""
    base, _, variant = profile.partition("-")
    return (PROFILE_ORDER.index(base) if base in PROFILE_ORDER else len(PROFILE_ORDER), base, variant)


def method_groups(runs: dict, parts: dict) -> dict[tuple[str, str], list[dict]]:
    """{(profile, method): the evaluation entries of its seeds}, profiles in :func:`profile_key` order."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for name in sorted(runs, key=lambda n: (profile_key(parts[n][0]), parts[n][2])):
        groups.setdefault(parts[name][:2], []).append(runs[name])
    return groups


def _rates(entries: list[dict]) -> str:
    """'100 %' (the mean over seeds)."""
    return f"{np.mean([100 * e['success_rate'] for e in entries]):.0f} %"


def _spls(entries: list[dict]) -> str:
    """'SPL 0.92' or, over seeds, 'per seed 100 and 98 %, SPL 0.92 (0.88–0.96)'."""
    spl = f"SPL {_spread([e['spl'] for e in entries], '.2f')}"
    if len(entries) == 1:
        return spl
    rates = [f"{100 * e['success_rate']:.0f}" for e in entries]
    return f"per seed {', '.join(rates[:-1])} and {rates[-1]} %, {spl}"


def beats(regional: list[float], baseline: list[float]) -> bool:
    """Whether the regional method's success rates (fractions, one per seed) beat the baseline's: ahead by
    at least MARGIN points on the mean, with every seed above every baseline seed."""
    diff = 100 * (float(np.mean(regional)) - float(np.mean(baseline)))
    return diff >= MARGIN and min(regional) > max(baseline)


def verdict(regional: list[float], baseline: list[float], other: str = "A3C") -> str:
    """How the regional method's success rates (fractions, one per seed) compare with ``other``'s."""
    diff = 100 * (float(np.mean(regional)) - float(np.mean(baseline)))
    if beats(regional, baseline):
        return f"beats {other} by {diff:.0f} points"
    if diff <= -MARGIN and max(regional) < min(baseline):
        return f"falls behind {other} by {-diff:.0f} points"
    if abs(diff) < MARGIN:
        return f"matches {other}" + (f" ({diff:+.0f} points)" if round(diff) else "")
    return f"is {abs(diff):.0f} points {'ahead of' if diff > 0 else 'behind'} {other}, but the seeds overlap"


def compute_note(regional: list[dict], a3c: list[dict], facts: dict[str, dict]) -> str:
    """A sentence for a comparison whose runs trained on different machines, in different precisions, or got
    frames more than 10 % apart in the same wall-clock budget ('' otherwise, or without the facts):
    ``facts`` by run folder (:func:`known_facts`)."""
    got = [[facts[e["run"]] for e in entries if e["run"] in facts] for entries in (regional, a3c)]
    if not all(got):
        return ""
    frames = [float(np.mean([f["frames"] for f in group])) for group in got]
    where = [sorted({f"{trained_on(f, 'an unrecorded machine')}, {f['precision']}" for f in group})
             for group in got]
    if where[0] == where[1] and abs(frames[1] / frames[0] - 1) <= 0.1:
        return ""
    return (f" Compute: the regional runs trained on {' and '.join(where[0])} and got {frames[0]:,.0f} frames, the A3C "
            f"runs on {' and '.join(where[1])} and got {frames[1]:,.0f} ({frames[1] / frames[0]:.2f}×) in their budget.")


def conclusions(title: str, data: dict, parts: dict, facts: dict[str, dict] | None = None) -> list[str]:
    """One sentence per profile from Table II's numbers: the regional method against A3C (and against
    itself without the auxiliary task, and the compute each got where it differs: ``facts`` of the runs by
    JSON name, :func:`known_facts`); a variant (e.g. sparse-split-hall) against its plain profile."""
    groups = method_groups(data["runs"], parts)
    by_folder = {data["runs"][name]["run"]: f for name, f in (facts or {}).items()}
    lines = []
    for profile in sorted({p for p, _ in groups}, key=profile_key):
        regional, a3c = groups.get((profile, "regional")), groups.get((profile, "a3c"))
        noaux = groups.get((profile, "regional-noaux"))
        base = profile.partition("-")[0]
        if regional and a3c:
            text = (f"- **{title}, {profile} profile**: the regional method crosses the route from the start in "
                    f"{_rates(regional)} of the trials ({_spls(regional)}), A3C in {_rates(a3c)} ({_spls(a3c)}): "
                    f"the regional method {verdict([e['success_rate'] for e in regional], [e['success_rate'] for e in a3c])}.")
            if noaux:
                text += f" Without the auxiliary task the regional method crosses in {_rates(noaux)} ({_spls(noaux)})."
            lines.append(text + compute_note(regional, a3c, by_folder))
        elif base != profile:
            for method in ("regional", "regional-noaux"):
                mine, plain = groups.get((profile, method)), groups.get((base, method))
                if mine and plain:
                    lines.append(
                        f"- **{title}, {profile}** (a variant of the {base} profile: other regions or options), "
                        f"{method}: crosses in {_rates(mine)} of the trials ({_spls(mine)}) against {_rates(plain)} "
                        f"({_spls(plain)}) for the {base} profile itself: it "
                        f"{verdict([e['success_rate'] for e in mine], [e['success_rate'] for e in plain], f'the {base} run')}.")
        elif regional or noaux:
            lines.append(f"- **{title}, {profile} profile**: regional {_rates(regional or noaux)} "
                         f"({_spls(regional or noaux)}); no A3C run to compare.")
    return lines


def failure_table(data: dict, parts: dict, facts: dict) -> list[str]:
    """Where each run's failed trials stopped (region of the last pose), and its weakest head at the end of training."""
    rows = []
    for name, e in data["runs"].items():
        failed = e["trials"] - e["successes"]
        if not failed:
            continue
        where = e.get("failed_in")
        where_text = "; ".join(f"{r}: {n}" for r, n in where.items()) if where else "N/A"
        final = (facts.get(name) or {}).get("final_success") or {}
        weakest = min(final, key=final.get) if final else None
        head = f"{weakest}: {_pct(final[weakest])}" if weakest else "N/A"
        rows.append(f"| {parts[name][0]} | {Path(e['run']).name} | {failed}/{e['trials']} | "
                    f"{_num(e['final_distance'], '.1f')} | {where_text} | {head} |")
    if not rows:
        return []
    return ["### Where the failed trials stopped", "",
            "The region of the last pose of each failed trial (trials from the task's start), the distance still "
            "to go (actions, mean over all trials), and the run's weakest region head at the end of training "
            f"(rolling success over its last {ROLLING} training episodes, random starts in the region).", "",
            "| profile | run | failed | distance left | stopped in (trials) | weakest head at the end |",
            "|---|---|---|---|---|---|", *rows, ""]


def _method_order(method: str) -> int:
    return METHODS.index(method) if method in METHODS else len(METHODS)


def first_point(points: list[dict], threshold: float = THRESHOLDS[-1]) -> dict | None:
    """The first checkpoint (a curve point) whose whole-route success reaches ``threshold``."""
    return next((point for point in points if point["success_rate"] >= threshold), None)


def first_minute(points: list[dict], threshold: float = THRESHOLDS[-1]) -> float | None:
    """Minutes of training of the first checkpoint whose whole-route success reaches ``threshold``."""
    point = first_point(points, threshold)
    return None if point is None else point["elapsed_s"] / 60


def curve_section(task: str, title: str, results: Path) -> tuple[list[str], dict[str, list[dict]]]:
    """The success-against-time figure and table from RESULTS/task<N>-curve.json; → (lines, {run: points})."""
    path = results_json(results, task, "curve")
    if not path.is_file():
        return [], {}
    data = json.loads(path.read_text())
    trials = data["settings"]["trials"]
    points = {name: entry["points"] for name, entry in data["runs"].items() if entry["points"]}
    panels: dict[str, dict[str, list[list[dict]]]] = {}
    for name in sorted(points, key=lambda n: (profile_key(run_parts(n)[0]), run_parts(n)[2])):
        profile, method, _ = run_parts(name)
        panels.setdefault(f"{profile} profile", {}).setdefault(method, []).append(points[name])
    from distnav.nav.curve import plot_success_against_time

    figure = results / f"task{task}_success_time.png"
    plot_success_against_time(panels, figure, trials)
    lines = [f"### Whole-route success against training time", "",
             f"![{title}: whole-route success against training time]({figure.name})", "",
             f"Every run kept a checkpoint each minute of training; each was evaluated from the task's start with "
             f"{trials} trials (at most {data['settings']['max_steps']} actions, actions sampled, evaluation seed "
             f"{data['settings']['seed']}); a regional checkpoint with a selector fit on its own encoder's embeddings "
             "(kNN or MLP, whichever scores better on held-out cells). Lines: mean over the seeds of a method; band: "
             "min–max.", "",
             f"| profile | run | checkpoints | first time at ≥ {THRESHOLDS[-1]:.0%} whole-route success | success at the "
             "last checkpoint |", "|---|---|---|---|---|"]
    for name in sorted(points, key=lambda n: (profile_key(run_parts(n)[0]), run_parts(n)[2], _method_order(run_parts(n)[1]))):
        profile, method, seed = run_parts(name)
        minute = first_minute(points[name])
        last = points[name][-1]
        lines.append(f"| {profile} | {Path(name).name} | {len(points[name])} | "
                     f"{'–' if minute is None else f'{minute:.1f} min'} | {last['successes']}/{last['trials']} at "
                     f"{last['elapsed_s'] / 60:.1f} min |")
    return lines + [""], points


def aux_section(parts: dict, facts: dict, runs: dict, curves: dict[str, list[dict]]) -> list[str]:
    """The auxiliary task at equal episodes (episodes to 80 % rolling success per region) and at equal
    wall-clock (minutes to 80 %, whole-route success over time and at the budget, frames/s), in one table."""
    rows = []
    for profile in sorted({p for p, _, _ in parts.values()}, key=profile_key):
        members = {m: [n for n in runs if parts[n][:2] == (profile, m) and n in facts]
                   for m in ("regional", "regional-noaux")}
        if not all(members.values()):
            continue

        def cell(method: str, value, spec: str) -> str:
            got = [value(n) for n in members[method]]
            reached = [v for v in got if v is not None]
            return (format(float(np.mean(reached)), spec) if reached else "–") + f" ({len(reached)}/{len(got)})"

        def row(measure: str, value, spec: str) -> str:
            return f"| {profile} | {measure} | {cell('regional', value, spec)} | {cell('regional-noaux', value, spec)} |"

        for region in facts[members["regional"][0]]["episodes"]:
            rows.append(row(f"{region}: episodes to {THRESHOLDS[-1]:.0%}",
                            lambda n, r=region: facts[n]["to"].get(r, [None, None])[-1], ",.0f"))
            rows.append(row(f"{region}: minutes to {THRESHOLDS[-1]:.0%}",
                            lambda n, r=region: (facts[n].get("minutes_to") or {}).get(r, [None, None])[-1], ".1f"))
        rows.append(row(f"whole route: minutes to ≥ {THRESHOLDS[-1]:.0%} (checkpoints)",
                        lambda n: first_minute(curves[runs[n]["run"]]) if runs[n]["run"] in curves else None, ".1f"))
        rows.append(row("whole route: Table II success at the budget (%)", lambda n: 100 * runs[n]["success_rate"], ".0f"))
        rows.append(row("frames/s", lambda n: facts[n]["frames"] / max(facts[n]["elapsed_s"], 1e-9), ",.0f"))
    if not rows:
        return []
    return ["### The auxiliary task, at equal episodes and at equal wall-clock", "",
            f"Per region: the episodes (equal episodes) and the minutes of training (equal wall-clock) to "
            f"{THRESHOLDS[-1]:.0%} rolling success ({ROLLING}-episode window, random starts in the region). Whole route: "
            f"the minutes to the first kept checkpoint that crosses the route in ≥ {THRESHOLDS[-1]:.0%} of its trials "
            "(the figure above), and Table II's success at the end of the same budget. Each cell: the mean over the "
            "seeds that got there (how many did, of how many).", "",
            "| profile | measure | with aux | without aux |", "|---|---|---|---|", *rows, ""]


def rebalance_section(parts: dict, facts: dict, runs: dict) -> list[str]:
    """The regional method with compute moved to the regions still learning (profile '<P>-rebalance') against the
    fixed split (profile '<P>'), same seed: per region the minutes to 80 % rolling success and the share of the
    frames it got; the minute by which every region got there; Table II at each run's budget."""
    lines = []
    for name, (profile, method, seed) in parts.items():
        if not profile.endswith("-rebalance") or method != "regional" or name not in facts:
            continue
        base = next((n for n, p in parts.items() if p == (profile[: -len("-rebalance")], method, seed) and n in facts), None)
        if base is None:
            continue
        pair = {"fixed split": facts[base], "rebalanced": facts[name]}

        def minutes(f: dict, region: str) -> str:
            value = (f.get("minutes_to") or {}).get(region, [None, None])[-1]
            return "–" if value is None else f"{value:.1f}"

        def share(f: dict, region: str) -> str:
            frames = f.get("head_frames") or {}
            return f"{100 * frames[region] / max(sum(frames.values()), 1):.0f}%" if region in frames else "–"

        def all_by(f: dict) -> str:
            got = [v[-1] for v in (f.get("minutes_to") or {}).values()]
            return "–" if not got or any(v is None for v in got) else f"{max(got):.1f}"

        rows = [f"| {r} | {minutes(pair['fixed split'], r)} | {minutes(pair['rebalanced'], r)} | "
                f"{share(pair['fixed split'], r)} | {share(pair['rebalanced'], r)} |" for r in facts[base]["episodes"]]

        lines += [f"### Compute moved to the regions still learning ({profile} against {profile[: -len('-rebalance')]})", "",
                  f"`--rebalance 0.9`: a worker whose region's rolling success reaches 90 % trains the regions below it "
                  f"(three updates in four). Per region: minutes of training to {THRESHOLDS[-1]:.0%} rolling success, and "
                  "the share of all frames spent on it.", "",
                  f"| region | fixed split: minutes to {THRESHOLDS[-1]:.0%} | rebalanced | fixed split: frames | rebalanced |",
                  "|---|---|---|---|---|", *rows,
                  f"| every region | {all_by(pair['fixed split'])} | {all_by(pair['rebalanced'])} | | |", "",
                  f"Whole route (Table II): fixed split {runs[base]['successes']}/{runs[base]['trials']}, SPL "
                  f"{_num(runs[base]['spl'], '.3f')} after {pair['fixed split']['elapsed_s'] / 60:.0f} min; rebalanced "
                  f"{runs[name]['successes']}/{runs[name]['trials']}, SPL {_num(runs[name]['spl'], '.3f')} after "
                  f"{pair['rebalanced']['elapsed_s'] / 60:.0f} min.", ""]
    return lines


def aux_figures(task: str, title: str, runs: dict, parts: dict, facts: dict, results: Path) -> list[str]:
    """Fig. 11–12: per profile, the regional method with and without the auxiliary task, each the mean over
    its seeds with a min–max band, x cut where both converged (or at the paper's 1,200 episodes)."""
    paired = any(parts[n][1] == "regional-noaux" for n in runs)
    lines = [f"### Training curves{' with and without the auxiliary task' if paired else ''} "
             f"({'Fig. 14' if task == 'real' else 'Fig. 11–12'})", ""]
    for profile in sorted({p for p, _, _ in parts.values()}, key=profile_key):
        names = sorted((n for n in runs if parts[n][0] == profile and parts[n][1] in ("regional", "regional-noaux")),
                       key=lambda n: (parts[n][1], parts[n][2]))
        present = [n for n in names if (Path(runs[n]["run"]) / "episodes.csv").is_file()]
        figure = results / f"task{task}_{profile}_aux.png"
        # Drawn from the runs' episodes.csv; where some folders are gone (runs of an earlier session), the
        # figure drawn with them is kept.
        redraw = bool(present) and (len(present) == len(names) or not figure.is_file())
        if not redraw and not figure.is_file():
            continue
        reached = [pair[-1] for n in names if n in facts for pair in facts[n]["to"].values()]
        converged = bool(reached) and all(e is not None for e in reached)
        cut = max(100, int(1.25 * max(reached))) if converged else PAPER_EPISODES
        if redraw:
            labels = ["with aux" if parts[n][1] == "regional" else "without aux" for n in present]
            try:
                plot_runs([Path(runs[n]["run"]) for n in present], figure, labels, smooth=ROLLING, dpi=70,
                          max_episode=cut, title=f"{title}, {profile} profile")
            except DistnavError as err:  # e.g. no finished episode yet
                lines += [f"*{profile} profile*: no figure ({err}).", ""]
                continue
        why = (f"1.25 × the last episode at which a region of these runs reached {THRESHOLDS[-1]:.0%} rolling success"
               if converged else f"the paper's x-axis; not every region of these runs reached {THRESHOLDS[-1]:.0%} "
               "rolling success")
        lines += [f"![{title}, {profile} profile: episode length and total reward per region]({figure.name})", "",
                  f"*{profile} profile*: episode length and total reward against episodes, one row per region; each "
                  f"line the mean over its seeds of a {ROLLING}-episode rolling mean, the band min–max; the x-axis is "
                  f"cut at {cut:,} episodes ({why}).", ""]
    return lines


def table_iii(data: dict, parts: dict) -> list[str]:
    """The paper's Table III (real environment): success, average hitting times, average length, per run, the paper's row beside."""
    lines = ["### Table III", "",
             "| profile | run | Success rate | Average hitting times | Average length | SPL |", "|---|---|---|---|---|---|"]
    for name, e in sorted(data["runs"].items(), key=lambda kv: (profile_key(parts[kv[0]][0]), parts[kv[0]][2])):
        lines.append(f"| {parts[name][0]} | {Path(e['run']).name} | {e['successes']}/{e['trials']} | "
                     f"{_num(e['avg_collisions'], '.2f')} | {_num(e['avg_length'], '.2f')} | {_num(e['spl'], '.3f')} |")
    paper = PAPER_TABLE_III
    lines += [f"| *the paper* | *Ours (Table III)* | {paper['successes']}/{paper['trials']} | {paper['avg_collisions']:.2f} | "
              f"{paper['avg_length']:.2f} | – |", "",
              "Hitting times and length over successful trials; the paper's row is its real robot's, in the real lab "
              "(ours: the same two regions and step, simulated).", ""]
    return lines


def task_title(task: str) -> str:
    return "the real environment" if task == "real" else f"Task {task}"


def task_section(task: str, data: dict, results: Path, facts: dict[str, dict]) -> list[str]:
    """One task's section: settings and commands, Table II (Table III for the real environment), training,
    failures, whole-route success against time, the auxiliary task both ways, Fig. 11–12. ``facts``: the
    runs' (:func:`known_facts`)."""
    settings = data["settings"]
    runs = data["runs"]
    title = task_title(task)
    lines = [f"## {title[0].upper() + title[1:]}" + (" (the paper's Table III)" if task == "real" else ""), ""]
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
        budget_option = {"real": "--real-budget", "3": "--task3-budget"}.get(task, "--budget")
        lines += [f"In one command: `python -m experiments.reproduce --tasks {task} "
                  f"{budget_option} {budgets[0] if budgets else '8m'} --resolution {resolutions[0] if resolutions else 64} "
                  f"--{'seeds' if task == '1' else 'task2-seeds'} {len(seeds)} --trials {settings['trials']}` "
                  "(it trains every configuration with as many seeds as the most-seeded one above).", ""]

    if task == "real":
        lines += table_iii(data, parts)
    missing = [name for name in runs if name not in facts]
    intro = ""
    if missing:
        intro = (f"{len(missing)} of these runs were trained and evaluated in an earlier session with the same "
                 "evaluation settings; their folders are not on this machine, so the training tables below lack "
                 "them (their budgets were not recorded in the evaluation): "
                 + ", ".join(f"{parts[n][0]}/{Path(runs[n]['run']).name}" for n in missing) + ".")
    lines += table_ii(data, parts, "### Table II (every run)", intro)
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
              "| profile | run | seed | budget | machine | precision | frames | frames/s | region: episodes (to 50 % / 80 %) | selector (held-out acc.) |",
              "|---|---|---|---|---|---|---|---|---|---|"]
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
                     f"{trained_on(f)} | {f.get('precision', 'fp32')} | {f['frames']:,} | {fps:,.0f} | {regions} | {sel} |")
    lines.append("")

    lines += failure_table(data, parts, facts)
    figures: dict[str, list[str]] = {}  # the figure of each run's trajectories (rows without one: the task's)
    for name, entry in runs.items():
        figures.setdefault(entry.get("trajectories", trajectories_png(results, task).name), []).append(name)
    for figure, names in figures.items():
        if (results / figure).is_file():
            shown = ", ".join(f"{parts[n][0]}/{Path(runs[n]['run']).name}" for n in names)
            lines += [f"![{title}: trajectories from the start]({figure})", "",
                      f"The first 20 trials from the task's start of {shown}, on the map; each point coloured by the "
                      "region whose head acted there.", ""]
    curve_lines, curves = curve_section(task, title, results)
    lines += curve_lines
    lines += aux_section(parts, facts, runs, curves)
    lines += rebalance_section(parts, facts, runs)
    lines += aux_figures(task, title, runs, parts, facts, results)
    return lines


def regions_section(results: Path) -> list[str]:
    """Regions found from the geometry against the hand-drawn ones (RESULTS/regions.json, `python -m
    experiments.regions`): per task the IoU of cells of each hand region with its best match, the mean over
    rooms, and the found regions that span two hand regions."""
    path = results / "regions.json"
    if not path.is_file():
        return []
    data = json.loads(path.read_text())
    lines = ["## Regions found from the geometry (`distnav scene regions`)", "",
             "The distance-transform segmentation of Bormann et al. (README, 'Regions found from the geometry') with its "
             "defaults, against each task's hand-drawn regions: per hand region the IoU of its cells with the found "
             "region that matches it best; a found region *spans* two hand regions when under 90 % of its cells lie in "
             "one. Written by `python -m experiments.regions`.", "",
             "| task | found | cut at | mean IoU | mean IoU, rooms | per hand region: IoU (best match) | spanning two |",
             "|---|---|---|---|---|---|---|"]
    for task, d in data.items():
        per = "; ".join(f"{n} {v['iou']:.2f} ({v['best']})" for n, v in d["per_hand"].items())
        spanning = ", ".join(f"{n} ({100 * d['within'][n]['fraction']:.0f}% in {d['within'][n]['in']})"
                             for n in d["straddling"]) or "none"
        rooms = "–" if d.get("mean_iou_rooms") is None else f"{d['mean_iou_rooms']:.3f}"
        lines.append(f"| {task_title(task)} | {len(d['found'])} | {d['threshold_m']:.2f} m | {d['mean_iou']:.3f} | "
                     f"{rooms} | {per} | {spanning} |")
    lines.append("")
    for task, d in data.items():
        if (results / d["figure"]).is_file():
            lines += [f"![{task_title(task)}: regions found from the geometry]({d['figure']})", ""]
    return lines + auto_regions_runs(results, data)


AUTO = "-auto-regions"
"""The profile suffix of the runs trained with `--regions auto` (`make reproduce ... --regions auto --variant auto-regions`)."""


def auto_regions_runs(results: Path, regions: dict) -> list[str]:
    """End to end: the regional method trained on the regions found from the geometry (profile '<P>-auto-regions')
    beside the same run on the hand-drawn regions (profile '<P>', same seed), whole route from the task's start
    and from random starts (TASK.json, TASK-random.json)."""
    rows = []
    for task in regions:
        path = results_json(results, task)
        if not path.is_file():
            continue
        start = json.loads(path.read_text())["runs"]
        random_path = results / f"task{task}-random.json"
        random = json.loads(random_path.read_text())["runs"] if random_path.is_file() else {}
        parts = {name: run_parts(e["run"]) for name, e in start.items()}
        for name, (profile, method, seed) in parts.items():
            if not profile.endswith(AUTO):
                continue
            base = next((n for n, p in parts.items() if p == (profile[: -len(AUTO)], method, seed)), None)
            for label, key in (("hand-drawn", base), (f"found ({len(regions[task]['found'])})", name)):
                if key is None:
                    continue
                e, r = start[key], random.get(key)
                far = "– | –" if r is None else f"{r['successes']}/{r['trials']} | {_num(r['spl'], '.3f')}"
                rows.append(f"| {task_title(task)} | {parts[key][0]} | {method}-s{seed} | {label} | "
                            f"{e['successes']}/{e['trials']} | {_num(e['spl'], '.3f')} | {far} | "
                            f"{_num(e['selector_accuracy'], '.1%')} |")
    if not rows:
        return []
    return ["### Trained on the regions found (`distnav train --regions auto`)", "",
            "The regional method on the regions found from the geometry against the same run on the hand-drawn "
            "regions, same budget and seed: 100 trials of the whole route from the task's start and from random "
            "starts; the selector's accuracy along the trajectories from the start.", "",
            "| task | profile | run | regions | success | SPL | success, random starts | SPL | selector |",
            "|---|---|---|---|---|---|---|---|---|", *rows, ""]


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
    lines = ["# distnav: the paper's Table II, Table III and Fig. 11–12 on a CPU", "",
             f"Generated by `python -m experiments.reproduce` (`make reproduce`) on "
             f"{datetime.date.today().isoformat()}, commit {commit()}.", "",
             f"Generated on: {machine()}. The machine each run trained on is in its task's training table "
             "(the CPU its config.yaml records; '–': a run from before distnav recorded it).", "",
             "Methods: *regional* = the distributed method (one A3C model per region, shared encoder, Hogwild, "
             "previous-frame auxiliary task); *regional-noaux* = the same without the auxiliary decoder; *a3c* = "
             "plain A3C over the whole task (one model, random starts, same number of workers and time). "
             "Profiles: *paper* = the paper's setting (Eq. 1 reward, lr 1e-3, random starts, heads see image and "
             "goal) and selectors on the embeddings; *shaped* = adds the geodesic-progress reward, ends a region "
             "episode that leaves by a wrong door, lr 3e-4, starts a quarter of the episodes at the region's entry "
             "(the task's start for A3C), gives the heads the last action, and lets the fine-tuned CNN selector "
             "compete (README, 'Profiles'); *sparse* = *shaped* without the progress reward (Eq. 1's reward). "
             "Seeds: worker k of a run uses the run's seed + k.", ""]
    sections, found = [], []
    for task in ("1", "2", "3", "real"):
        path = results_json(results, task)
        if not path.is_file():
            continue
        data = json.loads(path.read_text())
        facts = known_facts(results, data["runs"], task_regions(task))
        found += conclusions(task_title(task).capitalize() if task == "real" else task_title(task), data,
                             {name: run_parts(e["run"]) for name, e in data["runs"].items()}, facts)
        sections += task_section(task, data, results, facts)
    if found:
        lines += ["## What the numbers say", "",
                  f"Whole-route success from the task's start (Table II below), mean over seeds; 'beats' needs a lead of "
                  f"at least {MARGIN} points with the seeds' ranges apart, 'matches' a difference under {MARGIN}. "
                  "Written by `experiments/report.py` from the evaluation JSON, like every number here.", "",
                  *found, ""]
    lines += sections or ["No results yet: run `make reproduce`.", ""]
    lines += regions_section(results)
    if results_json(results / "precision", "1").is_file():
        lines += ["## Precision: bf16 against fp32", "",
                  "bf16 against fp32 on Task 1, and Task 1 at the paper's 256²: [precision/REPORT.md](precision/REPORT.md) "
                  "(`python -m experiments.precision`).", ""]
    studies = sorted(p.parent.name for p in results.glob("scaling*/REPORT.md"))
    if studies:
        lines += ["## How training cost grows with the route (Task 3)", ""]
        if "scaling" in studies:
            lines += ["Routes of 2, 4 and 6 regions in Task 3, both methods, shaped and sparse reward, success and time "
                      "to 80 % against the number of regions: [scaling/REPORT.md](scaling/REPORT.md) "
                      "(`python -m experiments.scaling`, `make scaling`).", ""]
        others = [f"[{name}/REPORT.md]({name}/REPORT.md)" for name in studies if name != "scaling"]
        if others:
            lines += ["The same study with another budget per route region (`--minutes-per-region`, `--results`; "
                      "each table says how long its runs trained): " + ", ".join(others) + ".", ""]
    if (results / "distributed" / "REPORT.md").is_file():
        lines += ["## Two ranks against one (torch.distributed)", "",
                  "Task 1 on two ranks against one at equal frames: [distributed/REPORT.md](distributed/REPORT.md) "
                  "(`python -m experiments.distributed`).", ""]
    if (results / "notes.md").is_file():
        lines += ["## Lab notes", "",
                  "How the profiles and defaults were chosen, probe by probe, is in the hand-written lab notebook "
                  "[notes.md](notes.md); the numbers above are the ones to quote.", ""]
    out = results / "REPORT.md"
    text = "\n".join(lines).rstrip() + "\n"
    atomic_write(out, lambda tmp: tmp.write_text(text))
    return out
