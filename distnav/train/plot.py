"""Training curves (paper Fig. 11/12): episode length and total reward against episodes, one row per region;
runs with one label (the seeds of a method) drawn as their mean with a min–max band; where a run validated its
handoffs (RUN/handoffs.csv, distnav.train.handoffs), a third column: each head's weakest handoff against frames."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.runs import RunDir

log = logging.getLogger("distnav")


CURVE_KEYS = ("episode", "length", "return", "success", "wall_time")
"""The episodes.csv columns a curve is drawn from (a run begun before ``wall_time`` existed has NaN there)."""


def read_episodes(run_dir: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """``RUN/episodes.csv`` → {region: {"episode", "length", "return", "success", "wall_time" (s): arrays sorted
    by episode}}. A missing or damaged file is a :class:`DistnavError` naming it (and the line)."""
    per_region: dict[str, list[dict]] = {}
    for row in RunDir(Path(run_dir)).episode_rows():
        per_region.setdefault(row["region"], []).append(row)
    curves = {}
    for region, rows in per_region.items():
        rows.sort(key=lambda r: r["episode"])
        curves[region] = {key: np.array([r.get(key, np.nan) for r in rows], dtype=float) for key in CURVE_KEYS}
    return curves


def _heads(run_dir: str | Path) -> list[str]:
    """The run's region models in the task's order, from its config.yaml; without one (a folder holding only
    episodes.csv) or with an unreadable one (said in a warning line), none: the curves keep the CSV's order."""
    run = RunDir(Path(run_dir))
    if not run.config.is_file():
        return []
    try:
        return run.heads()
    except DistnavError as err:
        log.warning("%s; its regions are drawn in the order of %s", err, run.episodes.name)
        return []


def read_weakest_handoffs(run_dir: str | Path) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """``RUN/handoffs.csv`` → {head: (frames, its weakest handoff's success rate at each validation)}; {} without one."""
    from distnav.train.handoffs import read_handoffs

    per_head: dict[str, dict[int, float]] = {}
    for row in read_handoffs(run_dir):
        rate = row["successes"] / max(row["episodes"], 1)
        at = per_head.setdefault(row["head"], {})
        at[row["frames"]] = min(rate, at.get(row["frames"], 1.0))
    return {head: (np.array(sorted(at)), np.array([at[f] for f in sorted(at)])) for head, at in per_head.items()}


def rolling_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Mean of each value and the up to ``window − 1`` before it (same length as ``values``)."""
    if window <= 1 or len(values) == 0:
        return values.astype(float)
    sums = np.cumsum(np.insert(values.astype(float), 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(0, idx - window)
    return (sums[idx] - sums[lo]) / (idx - lo)


def group_curve(curves: list[dict[str, np.ndarray]], key: str, smooth: int, max_episode: int | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Several runs' curves of one region as one: each run's ``key`` smoothed (:func:`rolling_mean`),
    cut to the episodes every run has (and ``max_episode``) → (episode, mean, min, max) over the runs."""
    n = min(len(c[key]) for c in curves)
    if max_episode is not None:
        n = min(n, int(max_episode))
    smoothed = np.stack([rolling_mean(c[key][:n], smooth) for c in curves])
    return np.arange(1, n + 1), smoothed.mean(axis=0), smoothed.min(axis=0), smoothed.max(axis=0)


def plot_runs(runs: list[str | Path], out: str | Path, labels: list[str] | None = None, smooth: int = 20,
              dpi: int = 110, max_episode: int | None = None, title: str | None = None) -> Path:
    """The runs' curves; rows = regions (in order of appearance), columns = episode length, total reward.

    Runs given the same label are one curve: the mean over them of each run's rolling mean, with a
    min–max band (e.g. the seeds of one method); a label of one run also shows its raw episodes,
    faintly. ``max_episode`` cuts the x-axis there."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not runs:
        raise DistnavError("plot: give at least one --run")
    labels = list(labels) if labels else [Path(r).name for r in runs]
    if len(labels) != len(runs):
        raise DistnavError(f"plot: {len(labels)} labels for {len(runs)} runs")
    data = [read_episodes(r) for r in runs]
    handoffs = [read_weakest_handoffs(r) for r in runs]
    columns = 3 if any(handoffs) else 2
    regions: list[str] = []
    for run, curves in zip(runs, data):  # the task's order (config.yaml), then any others
        for name in _heads(run) + list(curves):
            if name in curves and name not in regions:
                regions.append(name)
    if not regions:
        raise DistnavError(f"plot: the runs {', '.join(map(str, runs))} have no finished episodes yet")
    groups: dict[str, list[dict]] = {}
    for curves, label in zip(data, labels):
        groups.setdefault(label, []).append(curves)
    fig, axes = plt.subplots(len(regions), columns, figsize=(5 * columns, 2.8 * len(regions)), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, region in enumerate(regions):
        for col, (key, name) in enumerate((("length", "episode length"), ("return", "total reward"))):
            ax = axes[row][col]
            for k, (label, members) in enumerate(groups.items()):
                have = [c[region] for c in members if region in c]
                if not have:
                    continue
                colour = colours[k % len(colours)]
                episode, mean, low, high = group_curve(have, key, smooth, max_episode)
                if len(have) == 1:
                    ax.plot(episode, have[0][key][: len(episode)], color=colour, alpha=0.2, linewidth=0.8)
                else:
                    ax.fill_between(episode, low, high, color=colour, alpha=0.25, linewidth=0)
                ax.plot(episode, mean, color=colour, linewidth=1.8, label=label)
            ax.set_title(f"{region}: {name}")
            ax.set_xlabel("episode")
            ax.grid(alpha=0.3)
        if columns == 3:
            ax = axes[row][2]
            for k, label in enumerate(groups):
                for handoff, run_label in zip(handoffs, labels):
                    if run_label == label and region in handoff:
                        ax.plot(*handoff[region], color=colours[k % len(colours)], linewidth=1.5, marker=".")
            ax.set_ylim(-0.03, 1.03)
            ax.set_title(f"{region}: weakest handoff (validated)")
            ax.set_xlabel("frames")
            ax.grid(alpha=0.3)
    handles = [plt.Line2D([], [], color=colours[k % len(colours)], linewidth=1.8) for k in range(len(groups))]
    legend = [f"{label} ({len(members)} runs: mean, min–max)" if len(members) > 1 else label
              for label, members in groups.items()]
    height = 2.8 * len(regions)  # inches; the title and the legend take a fixed strip at the top
    title_in = 0.3 if title else 0.0
    if title:
        fig.suptitle(title, y=1 - 0.05 / height, va="top", fontsize=10)
    fig.legend(handles, legend, loc="upper center", bbox_to_anchor=(0.5, 1 - title_in / height),
               ncol=min(len(groups), 4), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 1 - (title_in + 0.22) / height))
    out = Path(out)
    suffix = out.suffix.lstrip(".") or "png"
    atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=dpi, format=suffix))
    plt.close(fig)
    return out
