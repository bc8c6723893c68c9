"""The procedural scene generator: validation, determinism, open doors, clear lanes, looks, files."""

from __future__ import annotations

import copy
from collections import deque

import numpy as np
import pytest
import trimesh
from scipy import ndimage

from distnav.config import load_task, load_yaml, resolve_task_path
from distnav.errors import ConfigError
from distnav.world.layout import (
    BUILTIN_PALETTES,
    MIN_DOOR_WIDTH,
    build_layout,
    keep_clear_zones,
    parse_layout,
)

BAND = (0.1, 1.4)
"""The agent's collision band above the floor, metres."""
TASKS = ["1", "2", "3", "real"]
WHERE = "experiments/bad.yaml: scene.layout"


# --------------------------------------------------------------------------------------------
# Helpers
# --------------------------------------------------------------------------------------------
def task_data(task: str) -> dict:
    """The task YAML as plain data (layout, start, goal, agent), straight from the file."""
    return load_yaml(resolve_task_path(task))


_BUILT: dict = {}


def built(task: str):
    """(layout, mesh, data) for a built-in task, built once per test session."""
    if task not in _BUILT:
        data = task_data(task)
        layout = parse_layout(data["scene"]["layout"], f"{task}: scene.layout")
        mesh = build_layout(layout, keep_free=[data["start"][:2], data["goal"][:2]])
        _BUILT[task] = (layout, mesh, data)
    return _BUILT[task]


def tri_boxes(mesh: trimesh.Trimesh) -> tuple[np.ndarray, np.ndarray]:
    """Per-triangle bounding boxes: (F, 3) lower and upper corners."""
    tris = mesh.triangles
    return tris.min(axis=1), tris.max(axis=1)


def geometry_in(mesh: trimesh.Trimesh, lo, hi) -> int:
    """How many triangles' bounding boxes overlap the open box lo..hi (a conservative test)."""
    tlo, thi = tri_boxes(mesh)
    return int(np.sum(np.all(tlo < np.asarray(hi), axis=1) & np.all(thi > np.asarray(lo), axis=1)))


def shared_wall(data: dict, door: dict) -> tuple[str, float]:
    """The wall a door is in, from the space boxes: ("x", c) for a wall at x = c, ("y", c) at y = c."""
    boxes = {s["name"]: s["box"] for s in data["scene"]["layout"]["spaces"]}
    a, b = boxes[door["between"][0]], boxes[door["between"][1]]
    for axis, (i, j) in (("x", (0, 2)), ("y", (1, 3))):
        for ca, cb in ((a[j], b[i]), (a[i], b[j])):
            if abs(ca - cb) < 1e-9:
                return axis, ca
    raise AssertionError(f"door {door} is not in a shared wall")


def obstacle_raster(mesh: trimesh.Trimesh, res: float = 0.05):
    """Top-down raster of every triangle touching the collision band (by bounding box: conservative)."""
    tlo, thi = tri_boxes(mesh)
    touching = (thi[:, 2] >= BAND[0]) & (tlo[:, 2] <= BAND[1])
    origin = mesh.bounds[0, :2] - 0.5
    shape = tuple((np.ceil((mesh.bounds[1, :2] - origin + 0.5) / res)).astype(int))
    blocked = np.zeros(shape, dtype=bool)
    i0 = np.floor((tlo[touching, :2] - origin) / res).astype(int)
    i1 = np.floor((thi[touching, :2] - origin) / res).astype(int)
    for (a, b), (c, d) in zip(i0, i1):
        blocked[a : c + 1, b : d + 1] = True
    return blocked, origin, res


def reachable(mesh: trimesh.Trimesh, start, step: float, radius: float = 0.2):
    """Lattice points reachable from ``start`` by 4-connected moves whose swept disc stays clear."""
    blocked, origin, res = obstacle_raster(mesh)
    clear = ndimage.distance_transform_edt(~blocked) * res > radius + res

    def free(p) -> bool:
        i, j = np.floor((np.asarray(p) - origin) / res).astype(int)
        return 0 <= i < clear.shape[0] and 0 <= j < clear.shape[1] and bool(clear[i, j])

    start = np.asarray(start, dtype=float)
    seen = {(0, 0)}
    queue = deque([(0, 0)])
    samples = np.linspace(0, 1, int(np.ceil(step / res)) + 1)[:, None]
    while queue:
        i, j = queue.popleft()
        a = start + step * np.array([i, j])
        for di, dj in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            n = (i + di, j + dj)
            if n in seen:
                continue
            path = a + samples * step * np.array([di, dj])
            if all(free(p) for p in path):
                seen.add(n)
                queue.append(n)
    return {tuple(start + step * np.array(c)) for c in seen}


def base_layout() -> dict:
    """A small valid layout: two rooms either side of a corridor."""
    return {
        "seed": 1,
        "spaces": [
            {"name": "office", "box": [0, 0, 4, 4], "furniture": "dense"},
            {"name": "corridor", "kind": "corridor", "box": [0, 4, 8, 6]},
            {"name": "lab", "box": [4, 6, 8, 10], "palette": "lab_white"},
        ],
        "doors": [
            {"between": ["office", "corridor"], "at": 2.0, "width": 1.0},
            {"between": ["corridor", "lab"], "at": 6.0, "width": 1.0},
        ],
    }


# --------------------------------------------------------------------------------------------
# The built-in tasks
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASKS)
def test_builtin_task_loads_with_load_task(task):
    cfg = load_task(task)
    layout = parse_layout(cfg.scene.layout, f"{cfg.source}: scene.layout")
    assert [s.name for s in layout.spaces] == [r.name for r in cfg.regions]


@pytest.mark.parametrize(
    "task, regions, min_area, step",
    [
        ("1", ["start_room", "corridor", "goal_room"], 60.0, 0.4),
        ("2", ["start_hall", "corridor", "goal_hall"], 120.0, 0.4),
        ("3", ["office_sw", "office_s2", "office_s3", "corridor_west", "office_n1", "office_n2", "lobby",
               "corridor_north", "office_w", "corridor_east", "office_e", "office_goal"], 450.0, 0.4),
        ("real", ["A", "B"], 0.0, 1.0),
    ],
)
def test_builtin_task_geometry(task, regions, min_area, step):
    layout, mesh, data = built(task)
    assert [r["name"] for r in data["regions"]] == regions
    assert layout.floor_area >= min_area
    assert data["agent"]["step"] == step
    # Every space lies inside some region.
    for space in layout.spaces:
        x0, y0, x1, y1 = space.box
        assert any(
            r["box"][0] <= x0 and r["box"][1] <= y0 and x1 <= r["box"][2] and y1 <= r["box"][3] for r in data["regions"]
        ), space.name
    # The goal and the door centres lie on the start's lattice; start and goal are 0.6 m from walls.
    start, goal = np.array(data["start"][:2]), np.array(data["goal"][:2])
    offset = (goal - start) / step
    assert np.allclose(offset, np.round(offset), atol=1e-9)
    for door in data["scene"]["layout"]["doors"]:
        axis, _ = shared_wall(data, door)
        along = start[0] if axis == "y" else start[1]
        assert abs((door["at"] - along) / step - round((door["at"] - along) / step)) < 1e-9
    half = layout.wall_thickness / 2
    for p in (start, goal):
        inside = [s for s in layout.spaces if s.box[0] < p[0] < s.box[2] and s.box[1] < p[1] < s.box[3]]
        assert len(inside) == 1
        x0, y0, x1, y1 = inside[0].box
        assert min(p[0] - x0, x1 - p[0], p[1] - y0, y1 - p[1]) - half >= 0.6
    # One mesh, z up, floor top at 0, walls to wall_height, under the triangle budget.
    assert isinstance(mesh, trimesh.Trimesh)
    assert np.isclose(mesh.bounds[0, 2], -layout.floor_thickness) and np.isclose(mesh.bounds[1, 2], layout.wall_height)
    assert 2_000 < len(mesh.faces) < 150_000


def test_task1_rooms_are_dense_and_task2_sparse():
    layout1, _, _ = built("1")
    layout2, _, _ = built("2")
    kinds1 = {s.name: s.furniture for s in layout1.spaces}
    assert kinds1["start_room"] == kinds1["goal_room"] == "dense"
    assert {s.furniture for s in layout2.spaces} == {"sparse"}
    assert {s.kind for s in layout2.spaces} == {"hall", "corridor"}


@pytest.mark.parametrize("task", TASKS)
def test_goal_is_reachable_on_the_lattice(task):
    _, mesh, data = built(task)
    points = reachable(mesh, data["start"][:2], data["agent"]["step"])
    assert any(np.allclose(p, data["goal"][:2]) for p in points)


def test_dense_rooms_are_crowded_but_traversable():
    layout, mesh, data = built("1")
    blocked, origin, res = obstacle_raster(mesh)
    points = np.array(sorted(reachable(mesh, data["start"][:2], 0.4)))
    for name in ("start_room", "goal_room"):
        x0, y0, x1, y1 = layout.spaces[layout.space_index(name)].box
        inner = np.array([x0, y0, x1, y1]) + np.array([0.15, 0.15, -0.15, -0.15])  # walls and decor excluded
        i0, j0 = np.floor((inner[:2] - origin) / res).astype(int)
        i1, j1 = np.floor((inner[2:] - origin) / res).astype(int)
        covered = blocked[i0:i1, j0:j1].mean()
        assert covered > 0.2, f"{name}: furniture covers only {covered:.0%} of the floor"
        lattice = ((points[:, 0] > x0) & (points[:, 0] < x1) & (points[:, 1] > y0) & (points[:, 1] < y1)).sum()
        possible = ((x1 - x0 - 0.5) / 0.4) * ((y1 - y0 - 0.5) / 0.4)
        assert lattice > 0.3 * possible, f"{name}: only {lattice} of ~{possible:.0f} lattice points reachable"


# --------------------------------------------------------------------------------------------
# Doors, lanes and keep-free points
# --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("task", TASKS)
def test_doors_are_open_with_walls_beside_and_a_lintel_above(task):
    """A door has a lintel above it; an ``opening`` (a corridor junction) is open to the wall's full height."""
    layout, mesh, data = built(task)
    t = layout.wall_thickness
    for door in data["scene"]["layout"]["doors"]:
        axis, c = shared_wall(data, door)
        w = door.get("width", 1.0)

        def box(u0, u1, z0, z1, depth=t / 2 + 0.3):
            lo, hi = [c - depth, u0, z0], [c + depth, u1, z1]
            if axis == "y":
                lo[:2], hi[:2] = lo[1::-1], hi[1::-1]
            return lo, hi

        a = door["at"]
        assert geometry_in(mesh, *box(a - w / 4, a + w / 4, *BAND)) == 0, f"door {door} is blocked"
        faces = t / 2 + 0.01  # deep enough to reach a wall's two faces (a wall is hollow: surfaces only)
        assert geometry_in(mesh, *box(a - w / 2 - 0.3, a - w / 2 - 0.1, *BAND, depth=faces)) > 0, "no wall beside"
        lintel = box(a - w / 4, a + w / 4, layout.door_height + 0.1, layout.wall_height - 0.1, depth=faces)
        if door.get("kind", "door") == "door":
            assert geometry_in(mesh, *lintel) > 0, "no lintel above"
        else:
            assert geometry_in(mesh, *lintel) == 0, f"opening {door} has a lintel"


@pytest.mark.parametrize("task", TASKS)
def test_no_furniture_in_door_zones_lanes_or_keep_free_squares(task):
    layout, mesh, data = built(task)
    zones = keep_clear_zones(layout, [data["start"][:2], data["goal"][:2]])
    kinds = [z.kind for z in zones]
    assert kinds.count("keep") == 2 and kinds.count("door") == 2 * len(layout.doors) and "lane" in kinds
    for zone in zones:
        r = zone.rect
        assert geometry_in(mesh, (r.x0 + 0.01, r.y0 + 0.01, 0.05), (r.x1 - 0.01, r.y1 - 0.01, 2.5)) == 0, zone
    for point in (data["start"], data["goal"]):
        assert any(z.kind == "keep" and z.rect.contains(point[0], point[1]) for z in zones)


def test_lanes_link_each_keep_free_point_to_each_door_of_its_space():
    layout, _, data = built("1")
    zones = keep_clear_zones(layout, [data["start"][:2], data["goal"][:2]])
    for point, space, door_x, door_y in (
        (data["start"], "start_room", 4.6, 6.0 - 0.6),
        (data["goal"], "goal_room", 9.4, 8.0 + 0.6),
    ):
        mask_cells = {}
        for z in zones:
            if z.space != space:
                continue
            for x in np.arange(z.rect.x0 + 0.05, z.rect.x1, 0.1):
                for y in np.arange(z.rect.y0 + 0.05, z.rect.y1, 0.1):
                    mask_cells[(round(x, 2), round(y, 2))] = True
        # Flood fill the union of clear rectangles from the point; it must reach the door zone.
        cell = lambda x, y: (round(np.floor(x * 10) / 10 + 0.05, 2), round(np.floor(y * 10) / 10 + 0.05, 2))  # noqa: E731
        todo, seen = [cell(*point[:2])], set()
        while todo:
            c = todo.pop()
            if c in seen or c not in mask_cells:
                continue
            seen.add(c)
            todo += [(round(c[0] + dx, 2), round(c[1] + dy, 2)) for dx, dy in ((0.1, 0), (-0.1, 0), (0, 0.1), (0, -0.1))]
        assert cell(door_x, door_y) in seen, f"no lane from {point[:2]} to the door of {space}"


def test_keep_free_point_outside_every_space_is_a_config_error():
    layout = parse_layout(base_layout(), WHERE)
    with pytest.raises(ConfigError, match=r"^experiments/bad.yaml: scene.layout: the keep-free point \(20, 1\)"):
        build_layout(layout, keep_free=[(20.0, 1.0)])


# --------------------------------------------------------------------------------------------
# Determinism and looks
# --------------------------------------------------------------------------------------------
def test_same_seed_same_mesh_and_other_seed_other_furniture():
    data = base_layout()
    keep = [(1.0, 1.0), (7.0, 9.0)]
    a = build_layout(parse_layout(data, WHERE), keep)
    b = build_layout(parse_layout(copy.deepcopy(data), WHERE), keep)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert np.array_equal(a.visual.vertex_colors, b.visual.vertex_colors)
    c = build_layout(parse_layout(dict(data, seed=2), WHERE), keep)
    blocked_a, blocked_c = obstacle_raster(a)[0], obstacle_raster(c)[0]
    assert blocked_a.shape == blocked_c.shape  # same building...
    moved = np.sum(blocked_a != blocked_c) * 0.05**2
    assert moved > 1.0, f"only {moved:.2f} m² of furniture footprint changed with the seed"  # ...other furniture


def test_faces_are_flat_coloured_and_share_no_vertices():
    _, mesh, _ = built("real")
    colours = mesh.visual.vertex_colors
    assert colours.dtype == np.uint8 and colours.shape == (len(mesh.vertices), 4)
    per_face = colours[mesh.faces]
    assert np.all(per_face.min(axis=1) == per_face.max(axis=1))
    assert len(np.unique(mesh.faces)) == mesh.faces.size
    assert np.all(colours[:, 3] == 255)


def test_spaces_look_different_and_palettes_apply():
    layout, mesh, _ = built("1")
    floor = (np.abs(mesh.triangles[:, :, 2]).max(axis=1) < 1e-9) & (mesh.face_normals[:, 2] > 0.99)
    centres = mesh.triangles_center
    means = []
    for space in layout.spaces:
        x0, y0, x1, y1 = space.box
        inside = floor & (centres[:, 0] > x0) & (centres[:, 0] < x1) & (centres[:, 1] > y0) & (centres[:, 1] < y1)
        faces = mesh.visual.vertex_colors[mesh.faces[inside, 0], :3].astype(float)
        assert len(faces) > 20 and faces.std(axis=0).max() > 3  # a pattern, not one flat colour
        means.append(faces.mean(axis=0))
    for i in range(len(means)):
        for j in range(i):
            assert np.abs(means[i] - means[j]).max() > 20  # the three floors differ clearly
    # A layout palette is used: its wall colour (shaded) shows up on the walls.
    data = base_layout()
    data["palettes"] = [{"name": "mint", "wall": [120, 250, 120], "floor": [90, 90, 90]}]
    data["spaces"][0]["palette"] = "mint"
    mesh = build_layout(parse_layout(data, WHERE), [(1.0, 1.0)])
    rgb = mesh.visual.vertex_colors[:, :3].astype(int)
    greenish = (rgb[:, 1] > 1.6 * rgb[:, 0]) & (rgb[:, 1] > 1.6 * rgb[:, 2]) & (rgb[:, 1] > 120)
    assert greenish.sum() > 30


def _first_hits(mesh: trimesh.Trimesh, origin, directions) -> tuple[np.ndarray, np.ndarray]:
    """Möller–Trumbore: (distance, face index) of each ray's first hit (inf, -1 for none)."""
    tris = mesh.triangles
    v0, e1, e2 = tris[:, 0], tris[:, 1] - tris[:, 0], tris[:, 2] - tris[:, 0]
    best_t = np.full(len(directions), np.inf)
    best_f = np.full(len(directions), -1)
    for k, d in enumerate(directions):
        p = np.cross(d, e2)
        det = np.einsum("ij,ij->i", e1, p)
        ok = np.abs(det) > 1e-12
        inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
        s = origin - v0
        u = np.einsum("ij,ij->i", s, p) * inv
        q = np.cross(s, e1)
        v = (q @ d) * inv
        t = np.einsum("ij,ij->i", e2, q) * inv
        hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 1e-6)
        if hit.any():
            f = np.argmin(np.where(hit, t, np.inf))
            best_t[k], best_f[k] = t[f], f
    return best_t, best_f


@pytest.mark.parametrize("task", ["1", "real"])
def test_every_surface_seen_from_the_start_and_goal_faces_the_camera(task):
    """The renderer culls back faces: what a camera sees must be front faces, never a hole."""
    _, mesh, data = built(task)
    angles = np.radians(np.arange(0, 360, 7.5))
    for point in (data["start"], data["goal"]):
        for height, pitch in ((1.2, 0.0), (1.2, -0.4), (1.2, 0.35), (0.5, 0.0)):
            dirs = np.stack([np.cos(angles) * np.cos(pitch), np.sin(angles) * np.cos(pitch), np.full_like(angles, np.sin(pitch))], 1)
            dist, faces = _first_hits(mesh, np.array([point[0], point[1], height]), dirs)
            hit = faces >= 0
            if pitch <= 0:
                assert hit.all(), "a ray escaped the building: a hole or a back face"
            facing = np.einsum("ij,ij->i", mesh.face_normals[faces[hit]], dirs[hit])
            assert np.all(facing < 0), "a camera would see a back face (culled: a hole in the image)"


def test_floors_are_visible_from_above_along_the_lanes():
    layout, mesh, data = built("2")
    zones = [z for z in keep_clear_zones(layout, [data["start"][:2], data["goal"][:2]]) if z.kind == "lane"]
    rng = np.random.default_rng(0)
    for zone in zones[:6]:
        r = zone.rect
        x, y = rng.uniform(r.x0 + 0.05, r.x1 - 0.05), rng.uniform(r.y0 + 0.05, r.y1 - 0.05)
        dist, face = _first_hits(mesh, np.array([x, y, 10.0]), np.array([[0.0, 0.0, -1.0]]))
        assert face[0] >= 0 and abs(10.0 - dist[0]) < 0.01  # the floor (or a 3 mm threshold): no ceiling


# --------------------------------------------------------------------------------------------
# Validation: every bad input is a one-line ConfigError naming the key path
# --------------------------------------------------------------------------------------------
def _set(path, value):
    def apply(data):
        target = data
        for key in path[:-1]:
            target = target[key]
        target[path[-1]] = value

    return apply


def _append_space(space):
    return lambda data: data["spaces"].append(space)


def _append_door(door):
    return lambda data: data["doors"].append(door)


BAD_INPUTS = [
    (_set(["doors", 1, "width"], 0.6), "doors[1].width: 0.6 is narrower than 0.9 m"),
    (_set(["doors", 0, "between"], ["office", "lab"]), "doors[0].between: spaces 'office'"),
    (_set(["doors", 0, "at"], 3.8), "doors[0].at: a 1 m door centred at x = 3.8 does not fit"),
    (_set(["doors", 1, "between"], ["corridr", "lab"]), "doors[1].between[0]: unknown space 'corridr' (did you mean 'corridor'?)"),
    (_append_space({"name": "annex", "box": [3, 3, 6, 4.5]}), "spaces[3].box: space 'annex'"),
    (_append_space({"name": "annex", "box": [8.05, 4, 10, 6]}), "spaces[3].box: space 'annex' is only 0.050 m from"),
    (_append_space({"name": "office", "box": [10, 0, 12, 4]}), "spaces[3].name: the space name 'office' is used twice"),
    (_set(["spaces", 0, "palette"], "ofice_blue"), "spaces[0].palette: unknown palette 'ofice_blue' (did you mean 'office_blue'?)"),
    (_set(["spaces", 0, "furniture"], "lots"), "spaces[0].furniture: 'lots' is not one of"),
    (_set(["spaces", 0, "furnitur"], "dense"), "spaces[0].furnitur: unknown key (did you mean 'furniture'?)"),
    (_set(["spaces", 2, "box"], [4, 6, 3, 10]), "spaces[2].box: expected [xmin, ymin, xmax, ymax]"),
    (_set(["door_height"], 3.2), "wall_height: 3.0 must be above door_height"),
    (_set(["wall_thickness"], 0.0), "wall_thickness: must be between"),
    (_append_door({"between": ["office", "corridor"], "at": 2.6}), "doors[2].at: the door overlaps doors[0]"),
    (_set(["palettes"], [{"name": "p", "wall": [300, 0, 0], "floor": [1, 2, 3]}]), "palettes[0].wall: colour components"),
    (_set(["seed"], "seven"), "seed: expected an integer"),
]


@pytest.mark.parametrize("mutate, message", BAD_INPUTS, ids=[m for _, m in BAD_INPUTS])
def test_bad_layout_is_a_config_error_naming_the_key(mutate, message):
    data = base_layout()
    mutate(data)
    with pytest.raises(ConfigError) as err:
        parse_layout(data, WHERE)
    text = str(err.value)
    assert text.startswith(f"{WHERE}.") and message in text, text
    assert "\n" not in text


def test_layout_that_is_not_a_mapping_is_a_config_error():
    with pytest.raises(ConfigError, match=r"^experiments/bad.yaml: scene.layout: expected a mapping"):
        parse_layout(["office"], WHERE)


def test_minimum_door_width_is_accepted():
    data = base_layout()
    data["doors"][0]["width"] = MIN_DOOR_WIDTH
    assert parse_layout(data, WHERE).doors[0].width == MIN_DOOR_WIDTH
    assert {"office_blue", "corridor_grey", "hall_stone"} <= set(BUILTIN_PALETTES)


# --------------------------------------------------------------------------------------------
# Files: what scene.py writes and the renderer reads back
# --------------------------------------------------------------------------------------------
def test_glb_round_trip_keeps_z_up_and_face_colours(tmp_path):
    _, mesh, _ = built("real")
    path = tmp_path / "scene.glb"
    mesh.export(path)
    back = trimesh.load(path, force="mesh")
    # trimesh writes the z-up coordinates as they are (no y-up conversion) and reads them back so.
    assert len(back.faces) == len(mesh.faces)
    assert np.allclose(back.bounds, mesh.bounds, atol=1e-5)
    order_a = np.lexsort(np.round(mesh.triangles_center, 4).T)
    order_b = np.lexsort(np.round(back.triangles_center, 4).T)
    assert np.allclose(mesh.triangles_center[order_a], back.triangles_center[order_b], atol=1e-4)
    colours_a = mesh.visual.vertex_colors[mesh.faces[:, 0]][order_a]
    colours_b = back.visual.vertex_colors[back.faces[:, 0]][order_b]
    assert np.array_equal(colours_a, colours_b)


def test_obj_export_keeps_vertex_colours(tmp_path):
    _, mesh, _ = built("real")
    path = tmp_path / "scene.obj"
    mesh.export(path, include_color=True)
    back = trimesh.load(path, force="mesh", process=False)
    assert np.allclose(back.vertices, mesh.vertices, atol=1e-6)
    assert np.array_equal(back.visual.vertex_colors, mesh.visual.vertex_colors)
