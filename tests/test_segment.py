"""Regions found from the geometry (distnav.world.segment, `distnav scene regions`, `--regions auto`): known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
import yaml

from conftest import assert_error, run
from distnav.config import load_regions_file, load_task
from distnav.world.segment import auto_regions, compare_regions
from distnav.world.world import World
from scenes import box, layout_task, walls_around, write_task


def segmented(path: Path, **options):
    world = World.load(path)
    found = auto_regions(world, **options)
    return world, found, compare_regions(world.cell_region, found.labels, world.region_names, found.names)


def assert_partition(world, found) -> None:
    """Every traversable cell in exactly one region, and every region connected on the lattice."""
    assert found.labels.shape == (world.grid.num_cells,) and found.labels.min() == 0
    assert set(np.unique(found.labels)) == set(range(len(found.names)))
    forward = world.grid.forward_cell_neighbours()
    for k in range(len(found.names)):
        cells = set(np.flatnonzero(found.labels == k).tolist())
        seen, todo = {min(cells)}, [min(cells)]
        while todo:
            c = todo.pop()
            for d in forward[c]:
                if d >= 0 and d in cells and d not in seen:
                    seen.add(int(d))
                    todo.append(int(d))
        assert seen == cells, f"{found.names[k]} is not connected"


def test_two_rooms_joined_by_one_doorway_are_two_regions_split_at_the_doorway(tmp_path):
    path = layout_task(tmp_path, "pair", [{"name": "a", "box": [0, 0, 5, 4]}, {"name": "b", "box": [5, 0, 10, 4]}],
                       [{"between": ["a", "b"], "at": 2.2, "width": 1.0}], (1.0, 2.2, 0), (9.0, 2.2, 0))
    world, found, compared = segmented(path)
    assert_partition(world, found)
    assert found.names == ["room_1", "room_2"]
    assert all(v["iou"] == 1.0 for v in compared["per_hand"].values()) and not compared["straddling"]


def test_rooms_off_a_corridor_are_one_region_each_and_nothing_crosses_a_door(tmp_path):
    rooms = [{"name": f"office{k}", "box": [4 * k, 0, 4 * k + 4, 4]} for k in range(4)]
    spaces = rooms + [{"name": "hall", "kind": "corridor", "box": [0, 4, 16, 6.4]}]
    doors = [{"between": [r["name"], "hall"], "at": 4 * k + 2.2, "width": 1.0} for k, r in enumerate(rooms)]
    world, found, compared = segmented(layout_task(tmp_path, "row", spaces, doors, (1.0, 1.0, 0), (15.4, 5.4, 0)))
    assert_partition(world, found)
    assert sorted(found.kinds).count("room") == 4 and "corridor" in found.kinds
    for k in range(4):
        assert compared["per_hand"][f"office{k}"]["iou"] >= 0.95  # a room is never split...
    assert not compared["straddling"]  # ...nor joined to the corridor across its door
    corridor_pieces = [n for n, v in compared["within"].items() if v["in"] == "hall"]
    assert corridor_pieces and all(found.kinds[found.names.index(n)] == "corridor" for n in corridor_pieces)


def test_an_open_hall_larger_than_the_maximum_is_split(tmp_path):
    path = layout_task(tmp_path, "hall", [{"name": "hall", "kind": "hall", "box": [0, 0, 12, 8]}], [],
                       (1.0, 1.0, 0), (11.0, 7.0, 0))
    world, found, _ = segmented(path, max_cells=200)
    assert_partition(world, found)
    sizes = np.bincount(found.labels)
    assert len(sizes) == int(np.ceil(world.grid.num_cells / 200)) >= 2 and sizes.max() <= 200
    assert set(found.kinds) == {"hall"}
    _, whole, _ = segmented(path, max_cells=world.grid.num_cells)  # under a larger maximum it stays one region
    assert len(whole.names) == 1


def test_a_single_small_room_is_one_region_and_the_command_says_so(tmp_path):
    path = layout_task(tmp_path, "cell", [{"name": "cell", "box": [0, 0, 4, 3]}], [], (0.8, 0.8, 0), (3.2, 2.0, 0))
    world, found, compared = segmented(path)
    assert found.names == ["room_1"] and compared["per_hand"]["cell"]["iou"] == 1.0
    code, out = run("scene", "regions", "--task", path)
    assert code == 0 and "1 region found" in out and "one region" in out


def test_a_narrow_gap_between_furniture_inside_a_room_is_not_a_doorway(tmp_path):
    """Two 1.9 m cabinets nearly partition the room (a 0.9 m gap between them, as wide as a door) and two desks
    stand 0.6 m apart: furniture below the top of a door never makes a doorway, so the room stays whole. The
    same partition as a wall (full height) is cut."""
    def room(partition_height: float) -> trimesh.Trimesh:
        return trimesh.util.concatenate([
            box([0, 0, -0.05], [6, 4, 0]), *walls_around(0, 0, 6, 4),
            box([2.9, 0.05, 0], [3.3, 1.55, partition_height]), box([2.9, 2.45, 0], [3.3, 3.95, partition_height]),
            box([4.2, 0.6, 0.72], [5.0, 1.1, 0.75]), box([4.2, 1.7, 0.72], [5.0, 2.2, 0.75]),
        ])

    regions = [{"name": "room", "box": [0, 0, 6, 4]}]
    cabinets = write_task(tmp_path / "c", room(1.9), name="cabinets", start=(0.6, 0.6, 0), goal=(5.4, 3.4, 0),
                          regions=regions)
    world, found, _ = segmented(cabinets)
    assert len(found.names) == 1
    wall = write_task(tmp_path / "w", room(3.0), name="wall", start=(0.6, 0.6, 0), goal=(5.4, 3.4, 0), regions=regions)
    _, split, _ = segmented(wall)
    assert len(split.names) == 2


def test_the_written_yaml_gives_the_same_cells_as_regions_auto(tmp_path):
    rooms = [{"name": f"office{k}", "box": [4 * k, 0, 4 * k + 4, 4]} for k in range(3)]
    spaces = rooms + [{"name": "hall", "kind": "corridor", "box": [0, 4, 12, 6.4]}]
    doors = [{"between": [r["name"], "hall"], "at": 4 * k + 2.2, "width": 1.0} for k, r in enumerate(rooms)]
    path = layout_task(tmp_path, "row3", spaces, doors, (1.0, 1.0, 0), (11.4, 5.4, 0))
    out, png = tmp_path / "regions.yaml", tmp_path / "regions.png"
    code, text = run("scene", "regions", "--task", path, "--out", out, "--png", png)
    assert code == 0 and out.is_file() and png.stat().st_size > 1000, text
    assert "mean IoU" in text and "room_1" in text
    from_file = World.load(load_regions_file(out, load_task(path)))
    data = yaml.safe_load(path.read_text())
    data["regions"] = "auto"  # `regions: auto` in a task YAML
    auto_path = tmp_path / "row3-auto.yaml"
    auto_path.write_text(yaml.safe_dump(data, sort_keys=False))
    auto = World.load(auto_path)
    assert auto.region_names == from_file.region_names
    assert np.array_equal(auto.cell_region, from_file.cell_region)


def test_train_with_regions_auto_records_the_regions_it_used(tmp_path):
    from conftest import TINY_TRAIN

    rooms = [{"name": "a", "box": [0, 0, 3, 3]}, {"name": "b", "box": [3, 0, 6, 3]}]
    path = layout_task(tmp_path, "two", rooms, [{"between": ["a", "b"], "at": 1.4, "width": 1.0}],
                       (1.0, 1.0, 0), (5.0, 2.2, 0))
    run_dir = tmp_path / "run"
    code, out = run("train", "--task", path, "--regions", "auto", "--out", run_dir, "--precision", "fp32", *TINY_TRAIN)
    assert code == 0, out
    saved = yaml.safe_load((run_dir / "config.yaml").read_text())
    assert [r["name"] for r in saved["task"]["regions"]] == ["room_1", "room_2"] and saved["heads"] == ["room_1", "room_2"]
    assert saved["train"]["regions"] == "auto"
    code, out = run("train", "--resume", run_dir, "--max-frames", "240")
    assert code == 0, out


def test_segmenting_a_scene_without_floor_is_one_line_and_status_2(tmp_path):
    path = write_task(tmp_path, trimesh.util.concatenate(walls_around(0, 0, 3, 3)), name="nofloor",
                      start=(1.0, 1.0, 0), goal=(2.0, 2.0, 0), regions=[{"name": "r", "box": [0, 0, 3, 3]}])
    assert_error(["scene", "regions", "--task", path], "nofloor")


def test_bad_limits_are_refused(tmp_path):
    path = layout_task(tmp_path, "cell", [{"name": "cell", "box": [0, 0, 4, 3]}], [], (0.8, 0.8, 0), (3.2, 2.0, 0))
    with pytest.raises(Exception, match="min_cells"):
        auto_regions(World.load(path), min_cells=50, max_cells=10)
