"""The built-in tasks build into worlds the paper's experiments need."""

import gymnasium as gym
import pytest

import distnav  # noqa: F401
from conftest import oracle_episode
from distnav.world.layout import parse_layout
from distnav.world.world import World


@pytest.mark.parametrize(
    "task, regions, min_free_floor, min_cells",
    [
        ("1", ["start_room", "corridor", "goal_room"], 60.0, 20),
        ("2", ["start_hall", "corridor", "goal_hall"], 120.0, 20),
        ("real", ["A", "B"], 0.0, 10),  # a 1 m lattice
    ],
)
def test_builtin_task_worlds(task, regions, min_free_floor, min_cells):
    world = World.load(task)
    summary = world.summary()
    assert world.route_regions == regions  # the route crosses every region, in order
    assert summary["free_floor_m2"] >= min_free_floor
    for name, count in summary["cells_per_region"].items():
        assert count >= min_cells, name
    for k, name in enumerate(regions[:-1]):
        assert world.next_region[k] == k + 1 and len(world.exit_cells[k]) >= 1


def test_task2_route_is_longer_than_task1():
    assert World.load("2").summary()["route_actions"] > World.load("1").summary()["route_actions"] + 30


def test_real_task_uses_a_one_metre_step():
    assert World.load("real").grid.step == 1.0


def test_task1_oracle_with_live_rendering_reaches_the_goal():
    env = gym.make("distnav/Task1-v0", resolution=32, cache=False)
    obs, info = env.reset(seed=0)
    expected = info["geodesic_distance"]
    steps = oracle_episode(env, limit=2 * expected + 2)
    obs, reward, terminated, truncated, info = steps[-1]
    assert terminated and len(steps) == expected and info["region"] == "goal_room"
    assert obs["image"].shape == (32, 32, 3) and obs["image"].std() > 5
    env.close()


def test_task3_is_an_office_floor_at_the_scale_of_an_s3dis_area():
    """Issue #12's building: ≥ 450 m² of free floor, ≥ 10 regions (offices of different sizes and palettes,
    a corridor with a turn, a hall), a route through ≥ 6 regions and ≥ 200 actions, every region trainable
    and every off-route region with a way out."""
    world = World.load("3")
    summary = world.summary()
    assert summary["free_floor_m2"] >= 450
    assert len(world.region_names) >= 10
    assert len(world.route_regions) >= 6 and summary["route_actions"] >= 200
    assert world.route_regions[0] == "office_sw" and world.route_regions[-1] == "office_goal"
    off_route = set(world.region_names) - set(world.route_regions)
    assert len(off_route) >= 4
    for name in world.region_names:  # every region has cells, and a way towards the goal
        k = world.region_index(name)
        assert summary["cells_per_region"][name] >= 50, name
        assert len(world.exit_cells[k]) >= 1, name
        assert name == "office_goal" or world.next_region[k] >= 0, name
    layout = parse_layout(world.task.scene.layout, "task3: scene.layout")
    rooms = [s for s in layout.spaces if s.kind == "room"]
    assert len(rooms) >= 8 and len({s.palette_name for s in rooms}) == len(rooms)
    assert max(s.area for s in rooms) > 1.3 * min(s.area for s in rooms)
    assert {s.kind for s in layout.spaces} == {"room", "corridor", "hall"}
    assert any(d.kind == "opening" for d in layout.doors)  # the corridor's turn
    assert min(d.width for d in layout.doors) <= 1.0  # narrow office doors


def test_task3_env_is_registered():
    env = gym.make("distnav/Task3-v0", resolution=16, cache=False)
    _, info = env.reset(seed=0)
    assert info["region"] == "office_sw" and info["geodesic_distance"] >= 200
    env.close()
