"""`distnav scene build|show|info|regions`: the world of a task."""

from __future__ import annotations

import json
from pathlib import Path

import click

from .options import agent_options, agent_overrides, backend_option, task_option


regions_file_option = click.option(
    "--regions", "regions_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
    help="A regions YAML to use instead of the task's regions (as `distnav train --regions FILE`).")


def _world(task, regions_file, agent_kwargs):
    """The World of ``task`` with its agent overrides and, where given, a regions file's regions."""
    from distnav.config import load_regions_file, load_task
    from distnav.world.world import World

    task_cfg = load_task(task, **agent_overrides(agent_kwargs))
    if regions_file is not None:
        task_cfg = load_regions_file(regions_file, task_cfg)
    return World.load(task_cfg)


@click.group()
def scene():
    """Build and inspect a task's scene: mesh, traversable grid, map and observation cache."""


@scene.command()
@task_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Also copy the mesh (.glb/.obj), grid and map PNG here.")
@click.option("--jobs", type=int, default=None, help="Rendering processes [default: one a core, fewer for a small scene].")
@click.option("--no-cache", is_flag=True, help="Skip rendering the observation cache.")
@click.option("--dense-views", is_flag=True,
              help="Also render the denser views of continuous motion (`--views dense`: distnav.world.views), "
                   "which a run or an evaluation asking for them would otherwise render first.")
@backend_option
@agent_options
def build(task, out, jobs, no_cache, dense_views, backend, **kwargs):
    """Build the scene mesh, grid, map PNG and observation cache of a task."""
    from distnav.world.topdown import save_map
    from distnav.world.world import World

    world = World.load(task, **agent_overrides(kwargs))
    summary = world.summary()
    click.echo(f"{world.task.name}: {summary['cells']} traversable cells ({summary['traversable_area_m2']} m²), "
               f"{summary['poses']} poses, route {summary['route_actions']} actions through "
               f"{' → '.join(summary['route_regions'])}")
    map_path = save_map(world, world.folder / "map.png")
    if not no_cache:
        path = world.ensure_cache(backend, jobs=jobs, progress=True)
        click.echo(f"observation cache: {path}")
    if dense_views:
        metres, degrees = world.view_grid.error_bounds()
        path = world.ensure_views(backend, jobs=jobs, progress=True)
        click.echo(f"dense views: {world.view_grid.num_views:,} ({len(world.view_grid.points):,} positions × "
                   f"{world.view_grid.headings} headings; a view ≤ {metres:.2f} m and {degrees:g}° off): {path}")
    if out is not None:
        written = world.export(out)
        save_map(world, Path(out) / "map.png")
        click.echo(f"wrote {', '.join(sorted(written))}, map.png to {out}")
    else:
        click.echo(f"scene folder: {world.folder} (map: {map_path})")


@scene.command()
@task_option
@click.option("--pose", nargs=3, type=float, required=True, metavar="X Y THETA_DEG",
              help="Camera pose: metres and degrees, global frame.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("view.png"))
@backend_option
@agent_options
def show(task, pose, out, backend, **kwargs):
    """Render the camera view from any pose (need not lie on the lattice)."""
    import numpy as np
    from PIL import Image

    from distnav.io import atomic_write
    from distnav.world.world import World

    world = World.load(task, **agent_overrides(kwargs))
    with world.renderer(backend) as renderer:
        image = world.render_pose(renderer, pose[0], pose[1], np.deg2rad(pose[2]))
    atomic_write(out, lambda tmp: Image.fromarray(image).save(tmp, format="PNG"))
    click.echo(f"wrote {out} ({image.shape[1]}×{image.shape[0]}, {renderer.backend})")


@scene.command()
@task_option
@regions_file_option
@click.option("--map", "map_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the top-down map (regions, exits, route) as a PNG here.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@backend_option
@agent_options
def info(task, regions_file, map_path, as_json, backend, **kwargs):
    """Cells per region, exits, route length and cache status."""
    from distnav.world import cache as obs_cache
    from distnav.world.topdown import save_map

    world = _world(task, regions_file, kwargs)
    if map_path is not None:
        click.echo(f"wrote {save_map(world, map_path)}", err=True)
    summary = world.summary()
    caches = sorted(p.name for p in world.folder.glob("obs-*.h5"))
    if backend != "auto":
        path = world.cache_path(backend)
        summary["cache"] = str(path) if obs_cache.is_valid_cache(path, world.cache_hash(backend)) else "not built"
    else:
        summary["cache"] = caches or "not built"
    if as_json:
        click.echo(json.dumps(summary, indent=2))
        return
    for key, value in summary.items():
        click.echo(f"{key:>20}: {value}")


@scene.command()
@task_option
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the regions YAML here (the form `distnav train --regions FILE` reads).")
@click.option("--png", "png_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also draw the regions, exits and route on the top-down map, as a PNG.")
@click.option("--min-cells", type=click.IntRange(min=1), default=None,
              help="Pieces with fewer traversable cells join a neighbour.  [default: 12]")
@click.option("--max-cells", type=click.IntRange(min=2), default=None,
              help="A region with more cells (an open hall) is cut into equal strips.  [default: 400]")
@click.option("--wall-band", nargs=2, type=float, default=None, metavar="LOW HIGH",
              help="Heights above the floor (metres) whose geometry counts as walls, not furniture.  [default: 2.0 2.08]")
@click.option("--json", "as_json", is_flag=True, help="Print JSON (regions, cells, comparison with the task's).")
@agent_options
def regions(task, out, png_path, min_cells, max_cells, wall_band, as_json, **kwargs):
    """Find the rooms and corridors of a task's scene from its geometry alone, cut at doorways.

    Prints each region's kind, cells, area and whether the route crosses it, and how the regions match
    the task's own (hand-drawn) ones; --out writes them as a regions YAML to inspect, edit and train with.
    """
    import dataclasses

    import numpy as np
    import yaml

    from distnav.config import load_task, to_dict
    from distnav.io import atomic_write
    from distnav.world import segment
    from distnav.world.topdown import save_map
    from distnav.world.world import World

    task_cfg = load_task(task, **agent_overrides(kwargs))
    hand = None if task_cfg.auto_regions else World.load(task_cfg)
    world = hand or World.load(task_cfg)  # regions: auto resolves them, with the defaults
    found = segment.auto_regions(world, min_cells or segment.MIN_CELLS, max_cells or segment.MAX_CELLS,
                                 tuple(wall_band) if wall_band else segment.WALL_BAND)
    auto_world = World.load(dataclasses.replace(world.task, regions=found.regions))
    step2 = world.grid.step**2
    route = set(auto_world.route_regions)
    rows = [{"name": n, "kind": k, "cells": int((found.labels == i).sum()),
             "area_m2": round(float((found.labels == i).sum() * step2), 2), "on_route": n in route}
            for i, (n, k) in enumerate(zip(found.names, found.kinds))]
    result = {"task": world.task.name, "threshold_m": found.threshold, "regions": rows}
    if hand is not None:
        compared = segment.compare_regions(hand.cell_region, found.labels, hand.region_names, found.names)
        ious = [v["iou"] for v in compared["per_hand"].values()]
        result["compared"] = {**compared, "mean_iou": round(float(np.mean(ious)), 4)}
    if out is not None:
        listing = [to_dict(r) for r in found.regions]
        text = (f"# Regions of {world.task.name} found by `distnav scene regions` (distance-transform segmentation cut "
                f"at doorways, threshold {found.threshold:.2f} m).\n# Order matters: a cell belongs to the first region "
                "whose outline holds it. Train with: distnav train --regions THIS_FILE\n"
                + yaml.safe_dump({"regions": [{k: v for k, v in r.items() if v is not None} for r in listing]},
                                 sort_keys=False, default_flow_style=None, width=120))
        atomic_write(Path(out), lambda tmp: tmp.write_text(text))
        result["out"] = str(out)
    if png_path is not None:
        save_map(auto_world, png_path, title=f"{world.task.name}: regions found from the geometry")
        result["png"] = str(png_path)
    if as_json:
        click.echo(json.dumps(result, indent=2))
        return
    click.echo(f"{world.task.name}: {len(rows)} region{'s' if len(rows) != 1 else ''} found (cores cut at "
               f"{found.threshold:.2f} m from the walls)" + ("; one region: the scene has no doorway to cut at"
                                                              if len(rows) == 1 else ""))
    click.echo(f"{'region':>14}  {'kind':8}  {'cells':>6}  {'area m²':>8}  route")
    for r in rows:
        click.echo(f"{r['name']:>14}  {r['kind']:8}  {r['cells']:6d}  {r['area_m2']:8.1f}  {'yes' if r['on_route'] else '-'}")
    if hand is not None:
        c = result["compared"]
        click.echo(f"against the task's regions: mean IoU {c['mean_iou']:.3f}; "
                   + ", ".join(f"{n} {v['iou']:.2f} ({v['best']})" for n, v in c["per_hand"].items()))
        click.echo("regions spanning two of the task's regions: " + (", ".join(
            f"{n} ({100 * c['within'][n]['fraction']:.0f}% in {c['within'][n]['in']})" for n in c["straddling"]) or "none"))
    for key in ("out", "png"):
        if key in result:
            click.echo(f"wrote {result[key]}")


@scene.command()
@task_option
@regions_file_option
@click.option("--png", "png_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Draw the graph over the map as a PNG here.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write the graph as JSON here (the form a run saves as graph.json).")
@agent_options
def graph(task, regions_file, png_path, json_path, **kwargs):
    """The region graph: regions, the doors between them and the lengths through each region."""
    from distnav.world.graph import write_graph
    from distnav.world.topdown import save_graph_map

    world = _world(task, regions_file, kwargs)
    region_graph = world.graph
    names = region_graph.region_names
    click.echo(f"{world.task.name}: {len(names)} regions, {len(region_graph.doors)} doors")
    for door in region_graph.doors:
        a, b = (names[k] for k in door.regions)
        click.echo(f"  door {door.id:2d} ({door.kind}): {a} ↔ {b} at ({door.centre[0]:.1f}, {door.centre[1]:.1f}), "
                   f"{len(door.cells[0]) + len(door.cells[1])} cells")
    for k, node in enumerate(region_graph.regions):
        others = ", ".join(names[j] for j in region_graph.neighbours(k))
        click.echo(f"  {node.name} ({node.kind}, {node.cells} cells): doors {node.doors} to {others}")
    if json_path is not None:
        write_graph(region_graph, json_path)
        click.echo(f"wrote {json_path}", err=True)
    if png_path is not None:
        click.echo(f"wrote {save_graph_map(world, region_graph, png_path)}", err=True)
