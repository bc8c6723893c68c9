"""The traversable grid on meshes with known answers."""

import numpy as np
import pytest
import trimesh

from distnav.world.grid import FORWARD, LEFT, RIGHT, bfs_from_sources, bfs_to_targets, build_grid
from scenes import box, two_rooms, walls_around

STEP, RADIUS, HEIGHT = 0.4, 0.2, 1.4


def grid_of(mesh, start=(0.6, 1.4), headings=4):
    return build_grid(mesh, start, STEP, RADIUS, HEIGHT, headings, 0.0)


def cells_in(grid, x0, y0, x1, y1):
    p = grid.positions
    return int(((p[:, 0] > x0) & (p[:, 0] < x1) & (p[:, 1] > y0) & (p[:, 1] < y1)).sum())


def test_wall_blocks_and_09m_doorway_lets_agent_through():
    grid = grid_of(two_rooms(door_width=0.9))
    assert cells_in(grid, 3.05, 0, 6, 3) == 36  # the far room is reached through the doorway
    door = grid.positions[np.isclose(grid.positions[:, 0], 3.0)]
    assert len(door) == 1 and np.isclose(door[0, 1], 1.4)  # only the doorway cell on the wall line
    # No cell within the agent's radius of the outer walls.
    assert grid.positions[:, 0].min() >= 0.05 + RADIUS and grid.positions[:, 1].max() <= 2.95 - RADIUS


def test_03m_gap_does_not_let_agent_through():
    grid = grid_of(two_rooms(gap=0.3))
    assert cells_in(grid, 2.9, 0, 6, 3) == 0
    assert cells_in(grid, 0, 0, 2.9, 3) == 36


def test_thin_table_top_blocks_its_footprint_plus_radius():
    without = grid_of(two_rooms())
    with_table = grid_of(two_rooms(table=True))
    # Table 1.1–1.9 × 1.9–2.5 at 0.72–0.75 m: cells within 0.2 m of it are gone, and only those.
    assert without.num_cells - with_table.num_cells == 9
    assert cells_in(with_table, 0.9, 1.7, 2.1, 2.7) == 0


def test_geometry_below_floor_clearance_and_above_agent_does_not_block():
    parts = [box([0, 0, -0.05], [3, 3, 0]), *walls_around(0, 0, 3, 3)]
    open_room = grid_of(trimesh.util.concatenate(parts))
    rug = box([0.5, 0.5, 0.0], [2.5, 2.5, 0.02])  # 2 cm rug: below the 0.1 m floor clearance
    lamp = box([0.5, 0.5, 1.6], [2.5, 2.5, 1.65])  # ceiling panel above the agent's 1.4 m
    assert grid_of(trimesh.util.concatenate(parts + [rug, lamp])).num_cells == open_room.num_cells


def test_no_floor_no_cells():
    parts = [box([0, 0, -0.05], [1.5, 3, 0]), *walls_around(0, 0, 3, 3)]  # floor only on the left half
    grid = grid_of(trimesh.util.concatenate(parts))
    assert grid.positions[:, 0].max() < 1.5


def test_pose_graph_semantics():
    grid = grid_of(two_rooms())
    h = grid.num_headings
    start = grid.cell_index()[(0, 0)] * h  # heading 0 = +x
    fwd = grid.next_pose[start, FORWARD]
    assert np.allclose(grid.pose_xyt(fwd), [1.0, 1.4, 0.0])
    assert np.isclose(grid.pose_xyt(grid.next_pose[start, LEFT])[2], np.pi / 2)
    assert np.isclose(grid.pose_xyt(grid.next_pose[start, RIGHT])[2], 3 * np.pi / 2)
    facing_west = start + 2  # heading 2 = −x, at x = 0.6 the wall is 0.55 m away: x = 0.2 is blocked
    assert grid.next_pose[facing_west, FORWARD] == -1


def test_shortest_path_lengths_match_a_plain_bfs():
    grid = grid_of(two_rooms(table=True))
    targets = np.arange(4)
    dist = bfs_to_targets(grid.next_pose, targets)
    # Reference: Dijkstra-free BFS from each pose forward until a target (small graph).
    from collections import deque

    for pose in range(0, grid.num_poses, 7):
        seen, queue = {pose: 0}, deque([pose])
        while queue:
            p = queue.popleft()
            if p in targets:
                break
            for q in grid.next_pose[p]:
                if q >= 0 and q not in seen:
                    seen[q] = seen[p] + 1
                    queue.append(q)
        assert dist[pose] == seen[p]


def test_a_search_from_sources_measures_what_searches_to_each_target_do():
    """bfs_from_sources(S)[t] is the fewest actions from any of S to t: the least over S of a search to t,
    through the allowed poses only."""
    grid = grid_of(two_rooms(table=True))
    sources = np.array([0, 5, 9])
    allowed = grid.positions[np.arange(grid.num_poses) // grid.num_headings][:, 0] < 3.0
    allowed[sources] = True
    assert (~allowed).any() and allowed.sum() > len(sources)
    for mask in (None, allowed):
        dist = bfs_from_sources(grid.next_pose, sources, mask)
        for pose in range(0, grid.num_poses, 5):
            back = bfs_to_targets(grid.next_pose, np.array([pose]), mask)[sources]
            back = back[back >= 0]
            assert dist[pose] == (back.min() if len(back) and (mask is None or mask[pose]) else -1), pose
    assert (dist[~allowed] == -1).all() and (dist[allowed] >= 0).any()


def test_each_cells_cost_from_each_door_is_a_search_from_the_door_not_one_from_the_cell():
    """goals.npz's door costs (the actions inside a region from each of its doors to each cell) come from one
    search a door side; they equal one search to each cell (the way they were computed, ~5 s on Task 3)."""
    from distnav.env import load_world
    from distnav.nav.goals import GoalResolver

    world = load_world(2, 64)
    resolver, h = GoalResolver(world.graph, world), world.grid.num_headings
    for cell in np.flatnonzero(world.cell_region >= 0)[::3]:
        k = int(world.cell_region[cell])
        dist = world.grid.distances_to(cell * h + np.arange(h), np.repeat(world.cell_region == k, h))
        expected = {}
        for d in world.graph.regions[k].doors:
            door = world.graph.doors[d]
            reach = dist[(door.cells[door.side(k)][:, None] * h + np.arange(h)[None]).ravel()]
            if (reach >= 0).any():
                expected[d] = float(reach[reach >= 0].min())
        assert resolver.door_costs(int(cell)) == expected, cell
    assert len(resolver.from_door(0, world.graph.regions[0].doors[0])) == world.grid.num_poses


def test_diagonal_moves_with_45_degree_turns():
    grid = grid_of(two_rooms(), headings=8)
    start = grid.cell_index()[(0, 0)] * 8 + 1  # 45°
    assert np.allclose(grid.pose_xyt(grid.next_pose[start, FORWARD])[:2], [1.0, 1.8])


def test_metres_to_a_cell_follow_forward_moves_and_cost_nothing_to_turn():
    grid = grid_of(two_rooms(table=True), headings=8)
    goal = grid.cell_index()[(0, 0)]
    metres = grid.metres_to([goal])
    assert metres[goal] == 0.0 and np.isfinite(metres).all()
    # The one-step neighbours: a straight step is 0.4 m, a diagonal one 0.4·√2 (no turn is charged).
    steps = {}
    for heading in range(8):
        nxt = grid.next_pose[goal * 8 + heading, FORWARD]
        if nxt >= 0:
            steps[heading % 2] = metres[nxt // 8]
    assert steps == pytest.approx({0: 0.4, 1: 0.4 * np.sqrt(2)})
    # Every cell is at least its straight-line distance away, and no farther than a neighbour's way plus the step.
    straight = np.linalg.norm(grid.positions - grid.positions[goal], axis=1)
    assert (metres >= straight - 1e-9).all()
    fwd = grid.forward_cell_neighbours()
    for cell in range(grid.num_cells):
        for nxt in fwd[cell][fwd[cell] >= 0]:
            step = np.linalg.norm(grid.positions[nxt] - grid.positions[cell])
            assert metres[cell] <= metres[nxt] + step + 1e-9


def test_y_up_glb_loads_like_the_z_up_original(tmp_path):
    from distnav.config import load_task
    from distnav.world.world import World
    from scenes import write_task

    mesh = two_rooms(table=True)
    z_up = World.load(write_task(tmp_path / "z", mesh))
    y_up_mesh = mesh.copy()
    y_up_mesh.apply_transform(np.array([[1, 0, 0, 0], [0, 0, 1, 0], [0, -1, 0, 0], [0, 0, 0, 1.0]]))  # z-up → y-up
    path = write_task(tmp_path / "y", y_up_mesh, name="tiny_y")
    task = load_task(path)
    assert task.scene.up_axis == "z"
    text = path.read_text().replace("up_axis: z", "up_axis: y")
    path.write_text(text)
    y_up = World.load(path)
    assert y_up.grid.num_cells == z_up.grid.num_cells
    assert np.array_equal(y_up.grid.cells, z_up.grid.cells)
    assert np.array_equal(y_up.grid.next_pose, z_up.grid.next_pose)


def test_floor_detected_when_not_given(tmp_path):
    from distnav.world.scene import detect_floor_height

    mesh = two_rooms(table=True)
    mesh.apply_translation([0, 0, 2.5])
    assert abs(detect_floor_height(mesh) - 2.5) < 0.03


def test_textured_obj_with_mtl_loads_and_renders_its_texture(tmp_path):
    """The S3DIS layout: rgb.obj + .mtl + texture image. Grid from geometry, pixels from the texture."""
    from PIL import Image

    from distnav.world.world import World
    from scenes import write_task

    mesh = trimesh.util.concatenate([box([0, 0, -0.05], [3, 3, 0]), *walls_around(0, 0, 3, 3)])
    green = Image.fromarray(np.tile(np.array([20, 200, 40], np.uint8), (8, 8, 1)))
    mesh.visual = trimesh.visual.TextureVisuals(uv=np.full((len(mesh.vertices), 2), 0.5), image=green)
    task = write_task(tmp_path, mesh, mesh_name="rgb.obj", start=(0.6, 0.6, 0), goal=(2.2, 2.2, 0),
                      regions=[{"name": "room", "box": [0, 0, 3, 3]}])
    assert {"rgb.obj", "material.mtl", "material_0.png"} <= {p.name for p in tmp_path.iterdir()}
    # The texture is multiplied by the diffuse colour Kd (OBJ convention); trimesh writes 0.4, scans 1.
    mtl = tmp_path / "material.mtl"
    mtl.write_text("\n".join("Kd 1.0 1.0 1.0" if ln.startswith("Kd ") else ln for ln in mtl.read_text().splitlines()))
    world = World.load(task)
    assert world.grid.num_cells == 36  # x, y in 0.6 … 2.6 on the 0.4 m lattice
    with world.renderer() as renderer:
        image = world.render_pose(renderer, 0.6, 0.6, np.pi / 4).reshape(-1, 3).astype(int)
    textured = (image[:, 1] > 150) & (image[:, 0] < 60) & (image[:, 2] < 80)
    assert textured.mean() > 0.5


def test_a_corrupt_grid_cache_is_rebuilt_but_a_programming_error_is_not_hidden(tmp_path, monkeypatch):
    from distnav.world import world as world_module
    from distnav.world.grid import Grid
    from scenes import tiny_task

    task = tiny_task(tmp_path / "task")
    first = world_module.World.load(task)
    grid_file = first.folder / "grid.npz"
    grid_file.write_bytes(b"garbage")  # a corrupt cache: rebuilt, silently
    assert world_module.World.load(task).grid.num_poses == first.grid.num_poses

    def broken(cls, arrays):
        raise TypeError("a bug in from_arrays")

    monkeypatch.setattr(Grid, "from_arrays", classmethod(broken))
    with pytest.raises(TypeError, match="a bug"):
        world_module.World.load(task)
