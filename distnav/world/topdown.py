"""Top-down maps in the style of the paper's Fig. 7(b) and Fig. 10: traversable vs blocked,
regions coloured, exits, start, goal and the shortest route; optionally trajectories."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from distnav.world.grid import RASTER_RES
from distnav.io import atomic_write

REGION_COLOURS = ["#4C72B0", "#55A868", "#C44E52", "#8172B2", "#CCB974", "#64B5CD", "#DD8452", "#937860",
                  "#DA8BC3", "#2A9D8F", "#8C8C3C", "#1D3557", "#E76F51", "#7FB800", "#6A4C93", "#A0A0A0"]
"""One colour per region, in the task's order (16 before they repeat)."""


def draw_map(world, ax, route: bool = True) -> None:
    """Draw ``world``'s map on the matplotlib axes ``ax`` (metres)."""
    import matplotlib.colors as mcolors

    grid = world.grid
    rows, cols = grid.floor.shape
    extent = [
        grid.raster_origin[0],
        grid.raster_origin[0] + cols * RASTER_RES,
        grid.raster_origin[1],
        grid.raster_origin[1] + rows * RASTER_RES,
    ]
    background = np.ones((rows, cols, 3))
    background[grid.floor] = [0.93, 0.93, 0.93]
    background[grid.obstacles] = [0.25, 0.25, 0.25]
    ax.imshow(background, origin="lower", extent=extent, interpolation="nearest")
    pos = grid.positions
    for k, name in enumerate(world.region_names):
        colour = mcolors.to_rgb(REGION_COLOURS[k % len(REGION_COLOURS)])
        sel = world.cell_region == k
        ax.scatter(pos[sel, 0], pos[sel, 1], s=12, marker="s", color=colour, label=name, linewidths=0)
        if len(world.region_names) > 3 and sel.any():  # name the region on the map where a legend is not enough
            cx, cy = np.median(pos[sel], axis=0)
            ax.text(cx, cy, name, fontsize=6, ha="center", va="center", zorder=6,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.75})
        exits = world.exit_cells[k]
        if len(exits) and world.next_region[k] >= 0:
            ax.scatter(pos[exits, 0], pos[exits, 1], s=30, marker="s", facecolors="none", edgecolors="black", lw=0.8)
    if route:
        xy = world.poses_xyt[world.shortest_route()][:, :2]
        ax.plot(xy[:, 0], xy[:, 1], color="black", lw=1.5, label=f"shortest route ({len(xy) - 1} actions)")
    sx, sy, st = world.poses_xyt[world.start_pose]
    ax.scatter([sx], [sy], s=120, marker="o", color="limegreen", edgecolors="black", zorder=5, label="start")
    ax.arrow(sx, sy, 0.4 * np.cos(st), 0.4 * np.sin(st), width=0.04, color="black", zorder=6)
    gx, gy = grid.positions[world.goal_cell]
    ax.scatter([gx], [gy], s=200, marker="*", color="gold", edgecolors="black", zorder=5, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")


def save_map(world, path: Path, title: str | None = None, trajectories=None) -> Path:
    """Write the map PNG to ``path`` (atomically). ``trajectories``: list of (P, 2) arrays or
    (xy, colours) pairs drawn on top."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    span = np.array(world.grid.floor.shape[::-1]) * RASTER_RES
    width = 10.0
    fig, ax = plt.subplots(figsize=(width, max(3.0, width * span[1] / max(span[0], 1e-6)) + 1.0))
    draw_map(world, ax, route=True)
    for traj in trajectories or []:
        if isinstance(traj, tuple):
            xy, colours = traj
            ax.scatter(xy[:, 0], xy[:, 1], c=colours, s=8, zorder=4)
        else:
            ax.plot(traj[:, 0], traj[:, 1], lw=0.8, alpha=0.6, zorder=4)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8)
    ax.set_title(title or f"{world.task.name}: traversable cells by region")
    fig.tight_layout()
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return Path(path)


def save_graph_map(world, graph, path: Path) -> Path:
    """Write the region graph over the map (atomically): regions as faint areas, each door a marker at its
    centre with its id, each door's edge drawn from one region's centre through the door to the other's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.colors as mcolors
    import matplotlib.pyplot as plt

    grid = world.grid
    rows, cols = grid.floor.shape
    extent = (grid.raster_origin[0], grid.raster_origin[0] + cols * RASTER_RES,
              grid.raster_origin[1], grid.raster_origin[1] + rows * RASTER_RES)
    span = np.array([cols, rows]) * RASTER_RES
    width = 10.0
    fig, ax = plt.subplots(figsize=(width, max(3.0, width * span[1] / max(span[0], 1e-6)) + 1.0))
    shade = np.ones((rows, cols, 4))
    shade[..., 3] = 0.0
    shade[grid.obstacles] = [0.25, 0.25, 0.25, 1.0]
    pos = grid.positions
    for k, node in enumerate(graph.regions):
        colour = mcolors.to_rgb(REGION_COLOURS[k % len(REGION_COLOURS)])
        sel = world.cell_region == k
        ax.scatter(pos[sel, 0], pos[sel, 1], s=40, marker="s", color=colour, alpha=0.18, linewidths=0, zorder=1)
        cx, cy, _ = node.centre
        ax.scatter([cx], [cy], s=60, color=colour, edgecolors="black", zorder=4)
        ax.text(cx, cy + 0.35, f"{node.name}\n({node.kind}, {node.cells} cells)", fontsize=6, ha="center",
                va="bottom", zorder=6, bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8})
    ax.imshow(shade, origin="lower", extent=extent, interpolation="nearest", zorder=2)
    for door in graph.doors:
        dx, dy = door.centre
        for r in door.regions:
            cx, cy, _ = graph.regions[r].centre
            ax.plot([cx, dx], [cy, dy], color="black", lw=1.2, zorder=3)
        marker = "D" if door.kind == "opening" else "s"
        ax.scatter([dx], [dy], s=50, marker=marker, color="orange", edgecolors="black", zorder=5)
        ax.text(dx, dy - 0.3, f"{door.id}", fontsize=6, ha="center", va="top", zorder=6)
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(f"{world.task.name}: {len(graph.regions)} regions, {len(graph.doors)} doors "
                 "(squares: doors, diamonds: openings; lines: region to door to region)", fontsize=9)
    fig.tight_layout()
    atomic_write(Path(path), lambda tmp: fig.savefig(tmp, dpi=110, format="png"))
    plt.close(fig)
    return Path(path)
