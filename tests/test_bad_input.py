"""Every bad input gives one clear line naming the file and the problem, exit status 2, and
leaves what exists untouched."""

import pytest
import yaml

from conftest import assert_error, run
from distnav.errors import RenderError
from scenes import two_rooms, write_task


@pytest.fixture()
def task(tmp_path):
    return write_task(tmp_path, two_rooms(table=True))


def edit(path, **changes):
    data = yaml.safe_load(path.read_text())
    for key, value in changes.items():
        data[key] = value
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def test_unknown_task():
    assert_error(["scene", "info", "--task", "7"], "unknown task '7'")


def test_missing_task_file(tmp_path):
    assert_error(["scene", "info", "--task", str(tmp_path / "nope.yaml")], "nope.yaml", "no such file")


def test_unparsable_yaml(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scene: {mesh: a.glb\nregions: [")
    assert_error(["scene", "info", "--task", str(bad)], "bad.yaml", "invalid YAML", "line")


def test_misspelled_key_suggests_the_right_one(task):
    data = yaml.safe_load(task.read_text())
    data["agent"]["resolutoin"] = 64
    task.write_text(yaml.safe_dump(data))
    assert_error(["scene", "info", "--task", str(task)], str(task), "agent.resolutoin", "did you mean 'resolution'")


def test_unknown_top_level_key(task):
    edit(task, goals=[1, 2, 0])
    assert_error(["scene", "info", "--task", str(task)], "goals: unknown key", "did you mean 'goal'")


def test_wrong_type(task):
    edit(task, start=[0.6, "left", 0])
    assert_error(["scene", "info", "--task", str(task)], "start[1]", "expected a number")


def test_missing_mesh(task):
    (task.parent / "scene.glb").unlink()
    assert_error(["scene", "info", "--task", str(task)], "scene.glb", "not found")


def test_corrupt_mesh(task):
    (task.parent / "scene.glb").write_bytes(b"glTF\x02\x00\x00\x00garbage" * 10)
    assert_error(["scene", "info", "--task", str(task)], "scene.glb", "cannot read mesh")


def test_region_with_no_free_cell(task):
    edit(task, regions=[{"name": "room_a", "box": [0, 0, 3, 3]}, {"name": "room_b", "box": [3, 0, 6, 3]},
                        {"name": "under_table", "box": [1.2, 2.0, 1.8, 2.4]}])
    assert_error(["scene", "info", "--task", str(task)], "under_table", "no traversable cell")


def test_start_inside_an_obstacle(task):
    edit(task, start=[1.4, 2.2, 0])  # under the table
    assert_error(["scene", "info", "--task", str(task)], "start", "[1.4, 2.2, 0]", "not traversable")


def test_goal_inside_a_wall(task):
    edit(task, goal=[3.0, 0.2, 0])
    assert_error(["scene", "info", "--task", str(task)], "goal", "inside an obstacle")


def test_goal_unreachable(tmp_path):
    mesh = two_rooms(gap=0.3)  # the far room is sealed off
    task = write_task(tmp_path, mesh)
    assert_error(["scene", "info", "--task", str(task)], "goal", "not reachable")


def test_no_working_gl_backend(task, monkeypatch):
    from distnav.world import render

    monkeypatch.delenv("DISTNAV_BACKEND_OK", raising=False)
    monkeypatch.delenv("PYOPENGL_PLATFORM", raising=False)
    monkeypatch.setattr(render, "_probe", lambda backend: "libEGL not found")
    with pytest.raises(RenderError, match="no working OpenGL backend"):
        render.select_backend("auto")


def test_existing_outputs_are_not_destroyed_by_a_failed_build(task, tmp_path):
    out = tmp_path / "out"
    code, output = run("scene", "build", "--task", str(task), "--out", str(out), "--no-cache")
    assert code == 0, output
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    edit(task, goal=[3.0, 0.2, 0])
    assert_error(["scene", "build", "--task", str(task), "--out", str(out)], "goal")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert not [p for p in out.iterdir() if p.name.startswith(".")]  # no temporary leftovers
