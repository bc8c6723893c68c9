"""The Gymnasium env: API, move/turn/hit/reward rules, termination, truncation, oracle, pixels."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import distnav  # noqa: F401  (registers the envs)
from conftest import oracle_episode
from distnav.env import GOAL_REWARD, STEP_REWARD, NavEnv
from scenes import two_rooms, write_task

FORWARD, LEFT, RIGHT = 0, 1, 2


@pytest.fixture(scope="module")
def task_path(tmp_path_factory):
    return write_task(tmp_path_factory.mktemp("env"), two_rooms(table=True))


@pytest.fixture()
def env(task_path):
    e = NavEnv(task_path)
    yield e
    e.close()


def test_gymnasium_check_env_passes(task_path):
    env = NavEnv(task_path, start="random")
    check_env(env, skip_render_check=True)
    env.close()


def test_registered_ids_make_envs(task_path):
    env = gym.make("distnav/Nav-v0", task=str(task_path), max_episode_steps=7)
    obs, info = env.reset(seed=0)
    assert obs["image"].shape == (32, 32, 3) and obs["image"].dtype == np.uint8
    for _ in range(7):
        obs, reward, terminated, truncated, info = env.step(RIGHT)
    assert truncated and not terminated
    assert {"distnav/Task1-v0", "distnav/Task2-v0"} <= set(gym.registry)


def test_observation_spaces_and_goal_in_global_frame(env):
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert np.allclose(obs["goal"], [5.4, 1.4, 0.0])
    assert np.array_equal(obs["last_action"], np.zeros(3, np.float32))
    assert info["pose"] == pytest.approx((0.6, 1.4, 0.0))
    assert info["region"] == "room_a" and info["collisions"] == 0
    assert info["geodesic_distance"] == 12


def test_forward_left_right_and_hits(env):
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(FORWARD)
    assert info["pose"] == pytest.approx((1.0, 1.4, 0.0))
    assert np.allclose(obs["last_action"], [0.4, 0.0, 0.0]) and reward == STEP_REWARD
    obs, *_, info = env.step(LEFT)
    assert info["pose"][2] == pytest.approx(np.pi / 2) and np.allclose(obs["last_action"], [0, 0, np.pi / 2])
    obs, *_, info = env.step(RIGHT)
    assert info["pose"][2] == pytest.approx(0.0) and np.allclose(obs["last_action"], [0, 0, -np.pi / 2])
    # Face −x and walk into the wall: the second forward from x = 0.6 is blocked.
    env.step(LEFT), env.step(LEFT)
    env.step(FORWARD)
    obs, reward, terminated, truncated, info = env.step(FORWARD)
    assert info["pose"] == pytest.approx((0.6, 1.4, np.pi))
    assert info["collisions"] == 1 and np.array_equal(obs["last_action"], np.zeros(3, np.float32))
    assert reward == STEP_REWARD and not terminated


def test_oracle_reaches_goal_in_exactly_the_shortest_path_length(env):
    obs, info = env.reset(seed=0)
    expected = info["geodesic_distance"]
    steps = oracle_episode(env, limit=2 * expected)
    obs, reward, terminated, truncated, info = steps[-1]
    total = sum(step[1] for step in steps)
    assert terminated and not truncated and info["is_success"]
    assert len(steps) == expected and reward == GOAL_REWARD
    assert total == pytest.approx(GOAL_REWARD + STEP_REWARD * (expected - 1))
    assert info["collisions"] == 0


def test_oracle_from_random_starts(task_path):
    env = NavEnv(task_path, start="random")
    for seed in range(5):
        obs, info = env.reset(seed=seed)
        d = info["geodesic_distance"]
        steps = oracle_episode(env, limit=2 * d + 2)
        *_, terminated, truncated, info = steps[-1]
        assert terminated and not truncated and info["is_success"] and len(steps) == d


def test_truncation_at_step_limit(task_path):
    env = NavEnv(task_path, max_episode_steps=3)
    env.reset(seed=0)
    results = [env.step(LEFT)[2:4] for _ in range(3)]
    assert results == [(False, False), (False, False), (False, True)]


def test_region_env_exit_and_leaving(task_path):
    env = NavEnv(task_path, region="room_a")
    world = env.world
    assert world.next_region == [1, -1]
    exit_cell = world.exit_cells[0]
    assert np.allclose(world.grid.positions[exit_cell], [[3.0, 1.4]])  # the doorway cell
    seen_regions = set()
    for seed in range(20):
        obs, info = env.reset(seed=seed)
        seen_regions.add(info["region"])
        assert np.allclose(obs["goal"], [5.4, 1.4, 0.0])  # still the global goal
    assert seen_regions == {"room_a"}
    # Walk the oracle: success at the doorway, +10, terminated.
    obs, info = env.reset(seed=3)
    obs, reward, terminated, truncated, info = oracle_episode(env, limit=2 * info["geodesic_distance"] + 2)[-1]
    assert terminated and reward == GOAL_REWARD and info["cell"] == exit_cell[0]
    # The goal region: start there, step out through the doorway → truncated without bonus.
    env_b = NavEnv(task_path, region="room_b")
    door_west = world.grid.cell_index()[(6, 0)] * 4 + 2  # (3.0, 1.4), room_a's doorway cell, facing −x
    env_b.reset(options={"pose": door_west})
    obs, reward, terminated, truncated, info = env_b.step(FORWARD)
    assert info["region"] == "room_a" and truncated and not terminated and reward == STEP_REWARD
    assert info["left_region"]


def test_seeded_resets_are_reproducible(task_path):
    a, b = NavEnv(task_path, start="random"), NavEnv(task_path, start="random")
    assert [a.reset(seed=s)[1]["pose"] for s in range(5)] == [b.reset(seed=s)[1]["pose"] for s in range(5)]


def test_cached_and_live_pixels_are_identical(task_path):
    cached = NavEnv(task_path, cache=True, start="random")
    live = NavEnv(task_path, cache=False, start="random")
    for seed in range(4):
        o1, _ = cached.reset(seed=seed)
        o2, _ = live.reset(seed=seed)
        assert np.array_equal(o1["image"], o2["image"])
        for action in (LEFT, FORWARD, RIGHT, FORWARD):
            o1 = cached.step(action)[0]
            o2 = live.step(action)[0]
            assert np.array_equal(o1["image"], o2["image"])
    assert o1["image"].std() > 0  # not a blank frame
    live.close()


def test_progress_shaping_adds_the_geodesic_progress_and_telescopes(task_path):
    plain, shaped = NavEnv(task_path), NavEnv(task_path, reward_shaping=0.1)
    for env in (plain, shaped):
        env.reset(seed=0)
    start_distance = shaped._dist[shaped.pose]
    total_plain = total_shaped = 0.0
    for action in (RIGHT, LEFT, LEFT, FORWARD):  # a detour first: shaping charges it, then pays it back
        _, r_plain, *_ = plain.step(action)
        before = shaped._dist[shaped.pose]
        _, r_shaped, *_, info = shaped.step(action)
        assert r_shaped == pytest.approx(r_plain + 0.1 * (before - info["geodesic_distance"]))
        total_plain, total_shaped = total_plain + r_plain, total_shaped + r_shaped
    for _ in range(2 * start_distance + 10):  # a step limit: an oracle that never arrives fails, not hangs
        action = shaped.oracle_action()
        _, r_plain, *_ = plain.step(action)
        _, r_shaped, terminated, truncated, info = shaped.step(action)
        total_plain, total_shaped = total_plain + r_plain, total_shaped + r_shaped
        if terminated or truncated:
            break
    assert terminated and info["is_success"]
    # Along any path the progress terms sum to c × the start's distance: nothing to farm by looping.
    assert total_shaped - total_plain == pytest.approx(0.1 * start_distance)


def test_a_turn_penalty_charges_each_turn_and_nothing_else(task_path):
    plain, charged = NavEnv(task_path, reward_shaping=0.1), NavEnv(task_path, reward_shaping=0.1, turn_penalty=0.05)
    for env in (plain, charged):
        env.reset(seed=0)
    for action in (RIGHT, LEFT, LEFT, FORWARD, RIGHT, FORWARD):
        _, r_plain, *_, info_plain = plain.step(action)
        _, r_charged, *_, info_charged = charged.step(action)
        assert info_charged["pose"] == pytest.approx(info_plain["pose"])  # the same walk
        assert r_charged == pytest.approx(r_plain - (0.05 if action != FORWARD else 0.0))
    with pytest.raises(Exception, match="turn_penalty"):
        NavEnv(task_path, turn_penalty=float("inf"))


def test_leaving_a_region_can_end_the_episode_as_a_failure(task_path):
    env_b = NavEnv(task_path, region="room_b", leave_region="fail")
    door_west = env_b.world.grid.cell_index()[(6, 0)] * 4 + 2  # (3.0, 1.4), room_a's doorway cell, facing −x
    env_b.reset(options={"pose": door_west})
    _, reward, terminated, truncated, info = env_b.step(FORWARD)
    assert info["left_region"] and terminated and not truncated and not info["is_success"]
    assert reward == STEP_REWARD
    # 'fail-timeout' charges the steps left to the limit: walking out is never cheaper than searching on.
    env_t = NavEnv(task_path, region="room_b", leave_region="fail-timeout", max_episode_steps=50)
    env_t.reset(options={"pose": door_west})
    env_t.step(1), env_t.step(2)  # turn left and back: two steps spent
    _, reward, terminated, truncated, info = env_t.step(FORWARD)
    assert info["left_region"] and terminated and not truncated and not info["is_success"]
    assert reward == pytest.approx(STEP_REWARD * (1 + 50 - 3))
    with pytest.raises(Exception, match="leave_region"):
        NavEnv(task_path, region="room_b", leave_region="bounce")
    with pytest.raises(Exception, match="reward_shaping"):
        NavEnv(task_path, reward_shaping=-1.0)


def test_entry_starts_put_episodes_where_the_route_enters_the_region(task_path):
    world = NavEnv(task_path).world
    door_east = world.grid.cell_index()[(7, 0)] * 4 + 0  # (3.4, 1.4) facing +x: one step past room_a's exit
    assert world.entry_poses("room_b").tolist() == [door_east]
    assert world.entry_poses("room_a").tolist() == [world.start_pose]  # the task's start lies in room_a
    assert world.entry_poses(None).tolist() == [world.start_pose]
    always_b = NavEnv(task_path, region="room_b", entry_starts=1.0)
    assert {always_b.reset(seed=s)[1]["pose_index"] for s in range(10)} == {door_east}
    whole = NavEnv(task_path, start="random", entry_starts=1.0)
    assert {whole.reset(seed=s)[1]["pose_index"] for s in range(10)} == {world.start_pose}
    half = NavEnv(task_path, region="room_b", entry_starts=0.5)
    starts = [half.reset(seed=s)[1]["pose_index"] for s in range(200)]
    assert 60 < starts.count(door_east) < 140 and len(set(starts)) > 20  # the rest stay uniform
    with pytest.raises(Exception, match="entry_starts"):
        NavEnv(task_path, region="room_b", entry_starts=1.5)


def test_a_past_exit_target_makes_the_step_across_the_door_part_of_the_region(task_path):
    env = NavEnv(task_path, region="room_a", region_target="past-exit", leave_region="fail")
    cells = env.world.grid.cell_index()
    door_east = cells[(6, 0)] * 4 + 0  # (3.0, 1.4), room_a's exit cell, facing +x
    # The exit cell is no longer the target: an episode may start there and must step across.
    _, info = env.reset(options={"pose": door_east})
    assert info["geodesic_distance"] == 1 and not info["is_success"]
    _, reward, terminated, _, info = env.step(FORWARD)
    assert terminated and info["is_success"] and reward == GOAL_REWARD
    assert info["region"] == "room_b" and not info["left_region"]
    assert set(env.world.target_poses("room_a", past_exit=True) // 4) == {cells[(7, 0)]}
    # The oracle from any start now ends one step into room_b; "exit" (the default) stops a step short.
    exit_env = NavEnv(task_path, region="room_a")
    for seed in range(5):
        ends = []
        for e in (env, exit_env):
            _, info = e.reset(seed=seed)
            *_, terminated, truncated, _ = oracle_episode(e, limit=2 * info["geodesic_distance"] + 2)[-1]
            assert terminated and not truncated
            ends.append(e.pose)
        assert [pose // 4 for pose in ends] == [cells[(7, 0)], cells[(6, 0)]]
    # The goal region's target is the goal either way.
    assert NavEnv(task_path, region="room_b", region_target="past-exit")._targets.sum() == len(env.world.goal_poses)
    with pytest.raises(Exception, match="region_target"):
        NavEnv(task_path, region="room_a", region_target="door")
