"""`distnav scene build|show|info`: the world of a task."""

from __future__ import annotations

import json
from pathlib import Path

import click

from distnav_cli.options import agent_options, agent_overrides, backend_option, task_option


@click.group()
def scene():
    """Build and inspect a task's scene: mesh, traversable grid, map and observation cache."""


@scene.command()
@task_option
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Also copy the mesh (.glb/.obj), grid and map PNG here.")
@click.option("--jobs", type=int, default=None, help="Rendering processes [default: one per region].")
@click.option("--no-cache", is_flag=True, help="Skip rendering the observation cache.")
@backend_option
@agent_options
def build(task, out, jobs, no_cache, backend, **kwargs):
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
@click.option("--regions", "regions_file", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="A regions YAML to use instead of the task's regions (as `distnav train --regions FILE`).")
@click.option("--map", "map_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the top-down map (regions, exits, route) as a PNG here.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON.")
@backend_option
@agent_options
def info(task, regions_file, map_path, as_json, backend, **kwargs):
    """Cells per region, exits, route length and cache status."""
    from distnav.config import load_regions_file, load_task
    from distnav.world import cache as obs_cache
    from distnav.world.topdown import save_map
    from distnav.world.world import World

    task_cfg = load_task(task, **agent_overrides(kwargs))
    if regions_file is not None:
        task_cfg = load_regions_file(regions_file, task_cfg)
    world = World.load(task_cfg)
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
