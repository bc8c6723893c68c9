"""experiments/results/scaling/REPORT.md (and scaling.png), generated from the scaling study's evaluation and
curve JSON files (experiments.scaling: ``k<k>/task3.json``, ``k<k>/task3-curve.json``) and its runs' facts.
Load (:func:`collect`), decide (:func:`series`, :func:`fit`, :func:`claim_lines`), render (:func:`write_report`);
no number is typed by hand."""

from __future__ import annotations

import datetime
import json
from pathlib import Path

import numpy as np

from distnav.io import atomic_write
from experiments.matrix import results_json, run_parts
from experiments.report import (THRESHOLDS, beats, commit, first_point, machine, read_facts, save_facts, trained_on,
                                verdict, write_lines)

TASK = "3"
"""The study's building: Task 3's route, shortened to its last k regions."""
CHECKPOINT_EVERY = 60.0
"""Seconds between two kept checkpoints of a run: the curve's points, whose first at ≥ 80 % is its time to 80 %."""


def collect(results: Path) -> tuple[list[dict], dict[Path, dict[str, dict]]]:
    """One row per run found in RESULTS/k<k>/task3.json (and its curve): k, profile, method, success, SPL,
    trials, minutes and frames trained (its last checkpoint), minutes and frames to ≥ 80 % whole-route success,
    and the machine and precision it trained in (read from its folder where it exists, else from
    RESULTS/k<k>/run_facts.json; None: not recorded); and per k folder the facts read from run folders this
    time (what the report stage saves there)."""
    rows, read = [], {}
    for folder in sorted(results.glob("k*"), key=lambda f: int(f.name[1:]) if f.name[1:].isdigit() else 0):
        if not folder.name[1:].isdigit() or not results_json(folder, TASK).is_file():
            continue
        k = int(folder.name[1:])
        data = json.loads(results_json(folder, TASK).read_text())
        known = read_facts(folder, data["runs"])
        read[folder], facts = known.read, known.by_name
        curves_path = results_json(folder, TASK, "curve")
        curves = json.loads(curves_path.read_text())["runs"] if curves_path.is_file() else {}
        for name, entry in data["runs"].items():
            profile, method, _ = run_parts(entry["run"])
            points = curves.get(entry["run"], {}).get("points", [])
            reached = first_point(points)
            fact = facts.get(name)
            rows.append({"k": k, "profile": profile, "method": method, "trials": entry.get("trials"),
                         "success": entry["success_rate"], "spl": entry["spl"], "length": entry["avg_length"],
                         "trained_min": max((p["elapsed_s"] for p in points), default=0.0) / 60,
                         "frames": max((p["frames"] for p in points), default=None),
                         "to_80": None if reached is None else reached["elapsed_s"] / 60,
                         "frames_to_80": None if reached is None else reached["frames"],
                         "checkpoints": len(points),
                         "machine": None if fact is None else trained_on(fact),
                         "precision": None if fact is None else fact["precision"]})
    return rows, read


def series(rows: list[dict]) -> dict[tuple[str, str], list[dict]]:
    """The rows of each (profile, method) pair that has runs, in order of k: one line of the figure, one fit."""
    pairs = sorted({(r["profile"], r["method"]) for r in rows})
    return {pair: sorted((r for r in rows if (r["profile"], r["method"]) == pair), key=lambda r: r["k"])
            for pair in pairs}


def fit_exponent(ks: list[int], values: list[float]) -> float | None:
    """b of values ≈ a·k^b (least squares in log–log), from points at two k at least."""
    if len(set(ks)) < 2:
        return None
    return float(np.polyfit(np.log(ks), np.log(values), 1)[0])


def fit(mine: list[dict]) -> tuple[list[int], float | None, float | None]:
    """The power-law fit of one series' time to 80 %: (each k a run reached it at, once and sorted; b of the
    minutes, b of the frames, fitted over every reaching run, so several seeds of a k are several points)."""
    got = [r for r in mine if r["to_80"] is not None]
    ks = [r["k"] for r in got]
    return (sorted(set(ks)), fit_exponent(ks, [max(r["to_80"], 1e-3) for r in got]),
            fit_exponent(ks, [max(r["frames_to_80"], 1) for r in got]))


def claim_lines(rows: list[dict], fits: dict[tuple[str, str], tuple]) -> list[str]:
    """One line per profile with runs of both methods: the regional method against A3C at each k both trained
    (:func:`experiments.report.verdict` of their seeds' success), where each reached 80 %, and whether the
    claim holds at every k, some or none."""
    lines = []
    for profile in sorted({r["profile"] for r in rows}):
        runs: dict[str, dict[int, list[dict]]] = {m: {} for m in ("regional", "a3c")}
        for r in rows:
            if r["profile"] == profile and r["method"] in runs:
                runs[r["method"]].setdefault(r["k"], []).append(r)
        ks = sorted(set(runs["regional"]) & set(runs["a3c"]))
        if not ks:
            continue
        said, held = [], []
        for k in ks:
            mine, theirs = ([r["success"] for r in runs[m][k]] for m in ("regional", "a3c"))
            compared = verdict(mine, theirs)
            said.append(f"at k = {k}, {100 * float(np.mean(mine)):.0f} % against {100 * float(np.mean(theirs)):.0f} %: "
                        f"the regional method {compared}")
            held.append(beats(mine, theirs))
        reached = {m: fits.get((profile, m), ([], None, None)) for m in runs}
        growth = []
        for m, name in (("regional", "the regional method"), ("a3c", "A3C")):
            ks_80, b_min, b_frames = reached[m]
            where = f"k = {', '.join(map(str, ks_80))}" if ks_80 else "no k"
            cost = "" if b_min is None else f" (time to 80 % ∝ k^{b_min:.2f} in minutes, k^{b_frames:.2f} in frames)"
            growth.append(f"{name} reached 80 % at {where}{cost}")
        holds = ("holds at every k measured" if all(held) else "holds at no k measured" if not any(held) else
                 f"holds at k = {', '.join(str(k) for k, h in zip(ks, held) if h)} only")
        lines.append(f"- **{profile}**: {'; '.join(said)}; {' and '.join(growth)}: the claim {holds}.")
    return lines


def write_report(results: Path) -> Path:
    results.mkdir(parents=True, exist_ok=True)
    rows, read = collect(results)
    for folder, fresh in read.items():  # the facts of the runs whose folders are here, kept for when they are not
        save_facts(folder, fresh)
    trials = sorted({r["trials"] for r in rows if r.get("trials")})
    lines = ["# distnav: how training cost grows with the route (Task 3, the scaling study)", "",
             f"Generated by `python -m experiments.scaling` (`make scaling`) on {datetime.date.today().isoformat()}, "
             f"commit {commit()}; on {machine()}. Each run's machine is in the table.", "",
             "Task 3's goal from where its route enters its k-th region from the goal (`--route-regions k`): the "
             "regional method trains the k route regions (one worker each), the A3C baseline plays in the same k "
             "regions with as many workers and the same wall-clock budget. Success and SPL: "
             f"{' or '.join(map(str, trials)) + ' ' if trials else ''}trials from the shortened route's start (the "
             f"evaluation JSON's). Time to {THRESHOLDS[-1]:.0%}: the first kept checkpoint (one every "
             f"{CHECKPOINT_EVERY:g} s) whose "
             f"trials from that start succeed ≥ {THRESHOLDS[-1]:.0%} ('–': none within the budget). Frames trained: at "
             "its last checkpoint (the same minutes give other frames where the machine ran at another speed).", ""]
    if not rows:
        return _write(results, lines + ["No results yet: run `make scaling`.", ""])
    lines += ["| k | profile | method | trained (min) | frames trained | success | SPL | time to 80 % (min) | "
              "frames to 80 % | machine, precision |", "|---|---|---|---|---|---|---|---|---|---|"]
    for r in sorted(rows, key=lambda r: (r["profile"], r["method"], r["k"])):
        to = "–" if r["to_80"] is None else f"{r['to_80']:.1f}"
        frames = "–" if r["frames_to_80"] is None else f"{r['frames_to_80']:,}"
        where = "not recorded" if r["machine"] is None else f"{r['machine']}, {r['precision']}"
        trained = "–" if r["frames"] is None else f"{r['frames']:,}"
        lines.append(f"| {r['k']} | {r['profile']} | {r['method']} | {r['trained_min']:.1f} | {trained} | "
                     f"{100 * r['success']:.0f}% | {r['spl']:.3f} | {to} | {frames} | {where} |")
    fits = {pair: fit(mine) for pair, mine in series(rows).items()}
    lines += ["", "Power-law fits against k (y ≈ a·k^b), where at least two k reached 80 %: of the minutes, and of "
              "the frames (which do not depend on the machine's speed, where the runs' machines differ):", ""]
    for (profile, method), (ks, b_min, b_frames) in fits.items():
        lines.append(f"- {profile}, {method}: " + ("too few points" if b_min is None else
                     f"minutes b = {b_min:.2f}, frames b = {b_frames:.2f} (from k = {', '.join(map(str, ks))})"))
    claims = claim_lines(rows, fits)
    if claims:
        lines += ["", "The paper's claim (regions make a route learnable that one A3C model, with the same workers "
                  "and wall clock, does not learn), per reward setting:", "", *claims]
    figure = results / "scaling.png"
    _plot(rows, figure)
    lines += ["", f"![success and time to 80 % against the route's regions]({figure.name})", ""]
    return _write(results, lines)


def _plot(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (left, right) = plt.subplots(1, 2, figsize=(9, 3.6))
    for (profile, method), mine in series(rows).items():
        style = {"linestyle": "-" if method == "regional" else "--", "marker": "o"}
        label = f"{method}, {profile}"
        left.plot([r["k"] for r in mine], [100 * r["success"] for r in mine], label=label, **style)
        reached = [r for r in mine if r["to_80"] is not None]
        right.plot([r["k"] for r in reached], [r["to_80"] for r in reached], label=label, **style)
    left.set(xlabel="route regions k", ylabel="whole-route success (%)", ylim=(-3, 103))
    right.set(xlabel="route regions k", ylabel="minutes to 80 % success")
    left.legend(fontsize=7)
    fig.tight_layout()
    atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=90, format="png"))
    plt.close(fig)


def _write(results: Path, lines: list[str]) -> Path:
    return write_lines(results / "REPORT.md", lines)
