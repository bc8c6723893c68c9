"""Fixed evaluation episodes for any-goal navigation (``distnav episodes``), in habitat-lab's PointNav manner.

:func:`sample_episodes` draws start and goal poses uniformly over the traversable cells with a seed (the
start with a uniform heading), keeps pairs at least ``min_actions`` apart, and records for each what a
PointNav episode records — its id, the start position and heading, the goal position, the geodesic
distance in metres and in actions — plus the regions and doors one shortest path crosses. The same world
and seed give the same file byte for byte (gzip without a timestamp). A file names its task and a hash of
its lattice and regions, so episodes of another task, agent step or region split are refused in one line.
"""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np

from distnav.errors import ConfigError
from distnav.nav import EPISODE_MIN_ACTIONS
from distnav.io import atomic_write
from distnav.config import stable_hash, to_dict
from distnav.world.grid import FORWARD

EPISODES_FORMAT = "distnav-episodes"
EPISODES_VERSION = 1
MIN_ACTIONS = EPISODE_MIN_ACTIONS
"""Fewest actions between an episode's start and goal (shorter pairs are drawn again)."""
DOOR_BUCKETS = ("0", "1", "2", "3+")
"""How evaluation groups episodes: by the doors on their shortest path."""


def scene_hash(world) -> str:
    """What episodes are tied to: the lattice (the scene's geometry and the agent's size and step) and the regions;
    not the camera, the start or the goal, so one file serves every run on the building."""
    return stable_hash(world.folder.name, to_dict(world.task.regions))


def door_bucket(doors: int) -> str:
    return DOOR_BUCKETS[min(int(doors), len(DOOR_BUCKETS) - 1)]


def crossings(world, path: np.ndarray) -> tuple[list[str], list[int]]:
    """The regions a pose path passes through (in order, each change once) and the doors it crosses."""
    graph = world.graph
    h = world.grid.num_headings
    cells = path // h
    regions = [int(world.cell_region[cells[0]])]
    doors: list[int] = []
    for a, b in zip(cells[:-1], cells[1:]):
        ra, rb = int(world.cell_region[a]), int(world.cell_region[b])
        if ra == rb:
            continue
        regions.append(rb)
        door = next((d for d in graph.regions[ra].doors if graph.doors[d].other(ra) == rb
                     and a in graph.doors[d].cells[graph.doors[d].side(ra)]), -1)
        doors.append(door)
    return [world.region_names[r] for r in regions], doors


def path_metres(world, path: np.ndarray) -> float:
    """Metres walked along a pose path (its forward moves; √2 steps for a diagonal one)."""
    grid = world.grid
    moves = [(p, q) for p, q in zip(path[:-1], path[1:]) if grid.next_pose[p, FORWARD] == q]
    lengths = [np.linalg.norm(grid.positions[q // grid.num_headings] - grid.positions[p // grid.num_headings])
               for p, q in moves]
    return float(np.sum(lengths)) if lengths else 0.0


def sample_episodes(world, count: int, seed: int = 0, min_actions: int = MIN_ACTIONS) -> dict:
    """``count`` episodes over every traversable cell of ``world`` (see the module docstring); → the file's data."""
    if count < 1:
        raise ConfigError(f"episodes: --count must be at least 1, got {count}")
    if min_actions < 1:
        raise ConfigError(f"episodes: --min-actions must be at least 1, got {min_actions}")
    grid = world.grid
    h = grid.num_headings
    rng = np.random.default_rng(seed)
    farthest = int(world.cell_distances(int(world.start_pose // h)).max())
    if farthest < min_actions:
        raise ConfigError(f"{world.task.name}: no two cells are {min_actions} actions apart (the farthest from the "
                          f"start: {farthest}); lower --min-actions")
    episodes: list[dict] = []
    while len(episodes) < count:
        start_cell, heading, goal_cell = int(rng.integers(grid.num_cells)), int(rng.integers(h)), int(
            rng.integers(grid.num_cells))
        distances = world.cell_distances(goal_cell)
        start_pose = start_cell * h + heading
        actions = int(distances[start_pose])
        if actions < min_actions:
            continue
        path = world.shortest_route(start_pose, distances)
        regions, doors = crossings(world, path)
        sx, sy = grid.positions[start_cell]
        gx, gy = grid.positions[goal_cell]
        episodes.append({
            "episode_id": str(len(episodes)),
            "start_position": [round(float(sx), 4), round(float(sy), 4)],
            "start_heading_deg": round(float(np.rad2deg(grid.heading_angle(heading))), 4),
            "goal_position": [round(float(gx), 4), round(float(gy), 4)],
            "geodesic_distance": round(path_metres(world, path), 4),
            "geodesic_actions": actions,
            "start_region": regions[0],
            "goal_region": regions[-1],
            "regions": regions,
            "doors": doors,
            "num_doors": len(doors),
        })
    return {"format": EPISODES_FORMAT, "version": EPISODES_VERSION, "task": world.task.name,
            "scene_hash": scene_hash(world), "seed": int(seed), "count": int(count), "min_actions": int(min_actions),
            "episodes": episodes}


def episode_options(episode: dict) -> dict:
    """NavEnv.reset options that play ``episode``: its start pose (θ in radians, the env's frame) and goal cell."""
    x, y = episode["start_position"]
    return {"pose": (float(x), float(y), float(np.deg2rad(episode["start_heading_deg"]))),
            "goal": tuple(float(v) for v in episode["goal_position"])}


def write_episodes(data: dict, path: str | Path) -> Path:
    """Write episodes as JSON, gzipped when the name ends in .gz (no timestamp: the same data, the same bytes)."""
    path = Path(path)
    text = (json.dumps(data, indent=1) + "\n").encode()
    if path.suffix == ".gz":
        text = gzip.compress(text, mtime=0)
    atomic_write(path, lambda tmp: tmp.write_bytes(text), size=len(text), what="episodes")
    return path


def read_episodes(path: str | Path, world) -> list[dict]:
    """The episodes of a file written by :func:`write_episodes`, checked to belong to ``world``."""
    path = Path(path)
    try:
        raw = path.read_bytes()
        data = json.loads(gzip.decompress(raw) if raw[:2] == b"\x1f\x8b" else raw)
    except (OSError, EOFError, gzip.BadGzipFile, json.JSONDecodeError, UnicodeDecodeError) as err:
        raise ConfigError(f"{path}: cannot read the episodes file ({err})") from None
    if not isinstance(data, dict) or data.get("format") != EPISODES_FORMAT:
        raise ConfigError(f"{path}: not a distnav episodes file (write one with `distnav episodes`)")
    if data.get("version") != EPISODES_VERSION:
        raise ConfigError(f"{path}: episodes file version {data.get('version')}, this distnav reads "
                          f"{EPISODES_VERSION}: write it again with `distnav episodes`")
    if data.get("task") != world.task.name or data.get("scene_hash") != scene_hash(world):
        raise ConfigError(f"{path}: these episodes belong to task '{data.get('task')}' "
                          f"{'with another scene, agent step or regions ' if data.get('task') == world.task.name else ''}"
                          f"— not to '{world.task.name}' as evaluated here: write them with `distnav episodes --task ...`")
    return list(data["episodes"])
