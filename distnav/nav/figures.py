"""Pictures of an evaluation: every run's trajectories on the top-down map (:func:`save_plot`) and one
trial as first-person frames beside the map (:func:`save_gif`).

matplotlib and PIL are imported inside the two functions: they are heavy, and only these pictures
need them, so importing the evaluation (or the CLI) stays fast.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.nav.evaluate import EvaluationReport
from distnav.nav.policies import OraclePolicy
from distnav.world.topdown import REGION_COLOURS, draw_map

UNSELECTED_COLOUR = "#333333"
"""The dots of a run without a selector."""


def save_plot(report: EvaluationReport, path: Path, max_trials: int = 20) -> Path:
    """Trajectories of every run (first ``max_trials`` trials) on the top-down map, one panel per run,
    each point coloured by the region whose head acted there (one colour for a run without selector)."""
    import matplotlib  # heavy, and only the pictures need it (module docstring)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in report.rows if r.kind == "run"] or [r for r in report.rows if r.name == OraclePolicy.name]
    if not rows:
        raise DistnavError("nothing to plot: the evaluation has no run")
    world = rows[0].world
    span = np.ptp(world.grid.positions, axis=0) + 2.0
    width = 7.0
    height = max(2.5, width * span[1] / max(span[0], 1e-6)) + 0.8
    fig, axes = plt.subplots(len(rows), 1, figsize=(width + 3, height * len(rows)), squeeze=False)
    for ax, row in zip(axes[:, 0], rows):
        draw_map(row.world, ax, route=True)
        rng = np.random.default_rng(0)
        for trial in row.trials[:max_trials]:
            # Trials share lattice points: a small offset per trial keeps their paths apart.
            xy = row.world.poses_xyt[trial.poses][:, :2] + rng.uniform(-0.25, 0.25, 2) * row.world.grid.step
            ax.plot(xy[:, 0], xy[:, 1], lw=0.6, alpha=0.5, color="black", zorder=3)
            if trial.selected is None:
                colours = UNSELECTED_COLOUR
            else:
                colours = [REGION_COLOURS[k % len(REGION_COLOURS)] for k in trial.selected]
            ax.scatter(xy[:-1, 0], xy[:-1, 1], c=colours, s=9, zorder=4, edgecolors="white", linewidths=0.3)
        s = row.summary
        ax.set_title(f"{row.name}: {s['successes']}/{s['trials']} successes "
                     f"(first {min(max_trials, len(row.trials))} trials; dots coloured by the selected region)")
        ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=7)
    fig.tight_layout()
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=100, format="png"))
    plt.close(fig)
    return Path(path)


def save_gif(report: EvaluationReport, path: Path, row_name: str | None = None, max_frames: int = 300,
             backend: str = "auto") -> Path:
    """One trial of a run (its first successful one, else its first) as first-person frames with the map
    beside them: the path so far, the agent, and the region acting. At most ``max_frames`` frames."""
    import matplotlib  # heavy, and only the pictures need them (module docstring)

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image, ImageDraw

    runs = [r for r in report.rows if r.kind == "run"]
    row = report.row(row_name) if row_name else (runs[0] if runs else report.rows[0])
    trial = next((t for t in row.trials if t.success), row.trials[0])
    world = row.world
    cache = world.open_cache(backend)

    # The map once, as pixels, with its data → pixel transform for drawing the agent on each frame.
    span = np.ptp(world.grid.positions, axis=0) + 1.0
    fig, ax = plt.subplots(figsize=(5.0, 5.0 * max(0.5, min(2.0, span[1] / max(span[0], 1e-6)))), dpi=90)
    draw_map(world, ax, route=False)
    ax.set_title(f"{row.name}: trial {row.trials.index(trial)} ({'success' if trial.success else 'failure'})",
                 fontsize=9)
    fig.tight_layout()
    fig.canvas.draw()
    background = np.asarray(fig.canvas.buffer_rgba())[:, :, :3].copy()
    xy_px = ax.transData.transform(world.poses_xyt[trial.poses][:, :2])
    xy_px[:, 1] = background.shape[0] - xy_px[:, 1]  # matplotlib counts pixels up, PIL down
    plt.close(fig)

    poses = trial.poses
    keep = np.unique(np.linspace(0, len(poses) - 1, min(max_frames, len(poses))).round().astype(int))
    size = max(256, background.shape[0])
    height = max(size, background.shape[0])
    frames = []
    for k in keep:
        view = Image.fromarray(np.array(cache.images[poses[k]])).resize((size, size), Image.NEAREST)
        panel = Image.fromarray(background)
        draw = ImageDraw.Draw(panel)
        if k > 0:
            draw.line([tuple(p) for p in xy_px[: k + 1]], fill=(0, 0, 0), width=2)
        theta = world.poses_xyt[poses[k], 2]
        px, py = xy_px[k]
        colour = "#000000"
        label = ""
        if trial.selected is not None and k < len(trial.selected):
            colour = REGION_COLOURS[trial.selected[k] % len(REGION_COLOURS)]
            label = f"  selected: {world.region_names[trial.selected[k]]}"
        draw.ellipse([px - 6, py - 6, px + 6, py + 6], fill=colour, outline=(0, 0, 0))
        draw.line([px, py, px + 14 * np.cos(theta), py - 14 * np.sin(theta)], fill=(0, 0, 0), width=2)
        frame = Image.new("RGB", (size + panel.width, height), (255, 255, 255))
        frame.paste(view, (0, 0))
        frame.paste(panel, (size, 0))
        ImageDraw.Draw(frame).text((4, 4), f"step {k}/{len(poses) - 1}{label}", fill=(255, 255, 255))
        frames.append(frame)

    def write(tmp: Path) -> None:
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:], duration=120, loop=0)

    atomic_write(Path(path), write)
    return Path(path)
