"""The built-in tasks build into worlds the paper's experiments need."""

import gymnasium as gym
import pytest

import distnav  # noqa: F401
from conftest import oracle_episode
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
