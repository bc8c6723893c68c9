"""A shorter route in the same building (`route_regions`, `distnav train --route-regions k`): the scaling study's tasks."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from conftest import TINY_TRAIN, run
from distnav.config import load_task
from distnav.env import NavEnv
from distnav.errors import ConfigError
from distnav.world.world import World
from scenes import layout_task


@pytest.fixture(scope="module")
def row(tmp_path_factory):
    """Three rooms in a row, a → b → c, doors between them; start deep in a, goal deep in c."""
    spaces = [{"name": n, "box": [3 * k, 0, 3 * k + 3, 3]} for k, n in enumerate("abc")]
    doors = [{"between": ["a", "b"], "at": 1.4, "width": 1.0}, {"between": ["b", "c"], "at": 1.4, "width": 1.0}]
    return layout_task(tmp_path_factory.mktemp("row"), "row", spaces, doors, (0.6, 0.6, 0), (8.2, 2.2, 0))


def test_a_shortened_route_starts_where_the_route_enters_its_kth_last_region(row):
    import dataclasses

    full = World.load(row)
    assert full.route_regions == ["a", "b", "c"] and list(full.play_regions) == [0, 1, 2]
    short = World.load(dataclasses.replace(load_task(row), route_regions=2))
    assert short.folder == full.folder and np.array_equal(short.cell_region, full.cell_region)  # the same building
    assert short.route_regions == ["b", "c"] and list(short.play_regions) == [1, 2]
    entry = next(p for p in full.shortest_route() if full.pose_region[p] == 1)
    assert short.start_pose == entry
    assert len(short.shortest_route()) < len(full.shortest_route())
    env = NavEnv(short.task, world=short, cache=False, start="random")  # random starts only in b and c
    starts = set()
    for seed in range(30):
        env.reset(seed=seed)
        starts.add(int(short.pose_region[env.pose]))
    env.close()
    assert starts == {1, 2}
    with pytest.raises(ConfigError, match="route_regions: 4 is more than the 3 regions"):
        World.load(dataclasses.replace(load_task(row), route_regions=4))


def test_train_and_evaluate_a_shortened_route(row, tmp_path):
    out = tmp_path / "run"
    code, text = run("train", "--task", row, "--route-regions", "2", "--out", out, "--precision", "fp32", *TINY_TRAIN)
    assert code == 0, text
    saved = yaml.safe_load((out / "config.yaml").read_text())
    assert saved["heads"] == ["b", "c"] and [w["region"] for w in saved["workers"]] == ["b", "c"]
    assert saved["task"]["route_regions"] == 2
    code, text = run("build-db", "--run", out, "--selector", "knn")
    assert code == 0, text
    code, text = run("evaluate", "--task", row, "--run", out, "--trials", "2", "--max-steps", "20", "--no-references")
    assert code == 0, text
    a3c = tmp_path / "a3c"
    code, text = run("train", "--task", row, "--route-regions", "2", "--regions", "none", "--out", a3c,
                     "--precision", "fp32", *TINY_TRAIN)
    assert code == 0, text
    assert len(yaml.safe_load((a3c / "config.yaml").read_text())["workers"]) == 2  # as many workers as regions in play
