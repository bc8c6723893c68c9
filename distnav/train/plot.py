"""Training curves (paper Fig. 11/12): episode length and total reward against episodes, one row per region."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import yaml

from distnav.errors import DistnavError
from distnav.io import atomic_write


def read_episodes(run_dir: str | Path) -> dict[str, dict[str, np.ndarray]]:
    """``RUN/episodes.csv`` → {region: {"episode", "length", "return", "success": arrays sorted by episode}}."""
    path = Path(run_dir) / "episodes.csv"
    if not path.is_file():
        raise DistnavError(f"{run_dir}: no episodes.csv (is this a run directory of `distnav train`?)")
    per_region: dict[str, list[dict]] = {}
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            per_region.setdefault(row["region"], []).append(row)
    curves = {}
    for region, rows in per_region.items():
        rows.sort(key=lambda r: int(r["episode"]))
        curves[region] = {
            key: np.array([float(r[key]) for r in rows]) for key in ("episode", "length", "return", "success")
        }
    return curves


def _heads(run_dir: str | Path) -> list[str]:
    """The run's region models in the task's order, from its config.yaml (empty if unreadable)."""
    try:
        heads = yaml.safe_load((Path(run_dir) / "config.yaml").read_text()).get("heads", [])
        return [str(h) for h in heads]
    except Exception:
        return []


def rolling_mean(values: np.ndarray, window: int) -> np.ndarray:
    """Mean of each value and the up to ``window − 1`` before it (same length as ``values``)."""
    if window <= 1 or len(values) == 0:
        return values.astype(float)
    sums = np.cumsum(np.insert(values.astype(float), 0, 0.0))
    idx = np.arange(1, len(values) + 1)
    lo = np.maximum(0, idx - window)
    return (sums[idx] - sums[lo]) / (idx - lo)


def plot_runs(runs: list[str | Path], out: str | Path, labels: list[str] | None = None, smooth: int = 20,
              dpi: int = 110) -> Path:
    """Overlay the runs' curves; rows = regions (in order of appearance), columns = length, total reward."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not runs:
        raise DistnavError("plot: give at least one --run")
    labels = list(labels) if labels else [Path(r).name for r in runs]
    if len(labels) != len(runs):
        raise DistnavError(f"plot: {len(labels)} labels for {len(runs)} runs")
    data = [read_episodes(r) for r in runs]
    regions: list[str] = []
    for run, curves in zip(runs, data):  # the task's order (config.yaml), then any others
        for name in _heads(run) + list(curves):
            if name in curves and name not in regions:
                regions.append(name)
    if not regions:
        raise DistnavError(f"plot: the runs {', '.join(map(str, runs))} have no finished episodes yet")
    fig, axes = plt.subplots(len(regions), 2, figsize=(10, 2.8 * len(regions)), squeeze=False)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, region in enumerate(regions):
        for col, (key, title) in enumerate((("length", "episode length"), ("return", "total reward"))):
            ax = axes[row][col]
            for k, (curves, label) in enumerate(zip(data, labels)):
                if region not in curves:
                    continue
                c = curves[region]
                colour = colours[k % len(colours)]
                ax.plot(c["episode"], c[key], color=colour, alpha=0.2, linewidth=0.8)
                ax.plot(c["episode"], rolling_mean(c[key], smooth), color=colour, linewidth=1.8, label=label)
            ax.set_title(f"{region}: {title}")
            ax.set_xlabel("episode")
            ax.grid(alpha=0.3)
    handles = [plt.Line2D([], [], color=colours[k % len(colours)], linewidth=1.8) for k in range(len(runs))]
    fig.legend(handles, labels, loc="upper center", ncol=min(len(runs), 4), frameon=False)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.35 / len(regions) / 2.8))
    out = Path(out)
    suffix = out.suffix.lstrip(".") or "png"
    atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=dpi, format=suffix))
    plt.close(fig)
    return out
