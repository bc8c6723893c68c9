"""Pictures of an evaluation: every run's trajectories on the top-down map (:func:`save_plot`) and one
trial as first-person frames beside the map (:func:`save_gif`, drawn by :mod:`distnav.nav.video`).

matplotlib and PIL are imported inside the functions: they are heavy, and only these pictures
need them, so importing the evaluation (or the CLI) stays fast.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.nav.evaluate import EvaluationReport
from distnav.nav.policies import OraclePolicy
from distnav.nav.video import REGION_ALPHA, draw_ground, write_report_episode  # noqa: F401  (REGION_ALPHA: the plots' too)
from distnav.world.topdown import REGION_COLOURS

UNSELECTED_COLOUR = "#333333"
"""The dots of a run without a selector."""
PLOT_TRIALS = 20
"""Trials of each run drawn by :func:`save_plot` (`distnav evaluate --plot`): its first ones."""


TITLE_WIDTH = 90
"""Characters of a panel title's line before it wraps (the figure is 10 inches wide at 10-point type)."""


def short_name(name: str, parts: int = 2) -> str:
    """A run's name as a panel title shows it: the last ``parts`` parts of its folder
    (``runs/reproduce/task3/shaped/regional-s1`` → ``shaped/regional-s1``); a reference row's name as it is."""
    pieces = [p for p in str(name).replace("\\", "/").split("/") if p]
    return "/".join(pieces[-parts:]) if len(pieces) > parts else str(name)


def draw_regions(world, ax) -> list:
    """The top-down map with each region as a faint filled area (one raster square per cell, ``REGION_ALPHA``),
    obstacles dark, the exits outlined (:func:`distnav.nav.video.draw_ground`, the ground of the videos too) and
    the start and goal marked: the ground the paths are drawn on.
    → legend handles of the regions (in the task's order), the start and the goal."""
    import matplotlib.colors as mcolors
    from matplotlib.lines import Line2D
    from matplotlib.patches import Patch

    draw_ground(world, ax)
    pos = world.grid.positions
    sx, sy, _ = world.poses_xyt[world.start_pose]
    gx, gy = pos[world.goal_cell]
    ax.scatter([sx], [sy], s=110, marker="o", color="limegreen", edgecolors="black", zorder=6)
    ax.scatter([gx], [gy], s=200, marker="*", color="gold", edgecolors="black", zorder=6)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    handles = [Patch(facecolor=mcolors.to_rgba(REGION_COLOURS[k % len(REGION_COLOURS)], 0.6), label=name)
               for k, name in enumerate(world.region_names)]
    return handles + [Line2D([], [], marker="o", ls="", color="limegreen", mec="black", label="start"),
                      Line2D([], [], marker="*", ls="", ms=12, color="gold", mec="black", label="goal")]


def save_plot(report: EvaluationReport, path: Path, max_trials: int = PLOT_TRIALS) -> Path:
    """Trajectories of every run (first ``max_trials`` trials) on the top-down map, one panel per run: the
    regions as faint areas, each path bold on top, every step coloured by the region whose head acted there
    (black for a run without selector), the shortest route thin and dashed."""
    import textwrap

    import matplotlib  # heavy, and only the pictures need it (module docstring)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection
    from matplotlib.lines import Line2D

    rows = [r for r in report.rows if r.kind == "run"] or [r for r in report.rows if r.name == OraclePolicy.name]
    if not rows:
        raise DistnavError("nothing to plot: the evaluation has no run")
    world = rows[0].world
    span = np.ptp(world.grid.positions, axis=0) + 2.0
    width = 7.0
    height = max(2.5, width * span[1] / max(span[0], 1e-6)) + 1.0
    fig, axes = plt.subplots(len(rows), 1, figsize=(width + 3, height * len(rows)), squeeze=False)
    for ax, row in zip(axes[:, 0], rows):
        handles = draw_regions(row.world, ax)
        route = row.world.poses_xyt[row.world.shortest_route()][:, :2]
        ax.plot(route[:, 0], route[:, 1], color="black", lw=0.8, ls="--", zorder=3)
        handles.append(Line2D([], [], color="black", lw=0.8, ls="--",
                              label=f"shortest route ({len(route) - 1} actions)"))
        rng = np.random.default_rng(0)
        for trial in row.trials[:max_trials]:
            # Trials share lattice points: a small offset per trial keeps their paths apart.
            xy = row.world.poses_xyt[trial.poses][:, :2] + rng.uniform(-0.25, 0.25, 2) * row.world.grid.step
            segments = np.stack([xy[:-1], xy[1:]], axis=1)
            colours: str | list[str]
            if trial.selected is None:
                colours = UNSELECTED_COLOUR
            else:
                colours = [REGION_COLOURS[k % len(REGION_COLOURS)] for k in trial.selected]
            # (ignored: matplotlib's stubs want a Sequence of segments; its docs, and it, take an (M, N, 2) array)
            ax.add_collection(LineCollection(segments, colors="white", linewidths=3.6,  # type: ignore[arg-type]
                                             alpha=0.8, zorder=4, capstyle="round"))
            ax.add_collection(LineCollection(segments, colors=colours,  # type: ignore[arg-type]
                                             linewidths=2.0, zorder=5, capstyle="round"))
            ax.scatter(xy[-1:, 0], xy[-1:, 1], s=18, marker="x" if not trial.success else "o",
                       color="black", zorder=6, linewidths=1.0)
        s = row.summary
        unselected = all(t.selected is None for t in row.trials[:max_trials])
        coloured = "no selector: paths in black" if unselected else "each step coloured by the region whose head acted"
        title = (f"{short_name(row.name)}: {s['successes']}/{s['trials']} successes (first "
                 f"{min(max_trials, len(row.trials))} trials; {coloured})")
        ax.set_title("\n".join(textwrap.wrap(title, TITLE_WIDTH)), fontsize=10)
        ax.legend(handles=handles, loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    fig.tight_layout()
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    plt.close(fig)
    return Path(path)


def save_gif(report: EvaluationReport, path: Path, row_name: str | None = None, backend: str = "auto") -> Path:
    """One trial of a run (its first successful one, else its first) as a GIF of first-person frames beside the
    map (:mod:`distnav.nav.video`'s drawing; at most :data:`~distnav.nav.video.GIF_MAX_FRAMES` frames)."""
    return write_report_episode(report, Path(path), row_name, backend, kind="gif")
