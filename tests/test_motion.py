"""Continuous motion (distnav.world.motion): the noise models' draws, contact without sliding, odometry, seeds."""

from __future__ import annotations

import math

import numpy as np
import pytest

from distnav.errors import ConfigError
from distnav.world.grid import FORWARD, LEFT, RIGHT, build_grid
from distnav.world.motion import (LEAST, NOISE_MODELS, TRUNCATE, Motion, check_motion, dead_reckon, nearest_pose,
                                  noise_model)
from scenes import two_rooms

STEP, RADIUS, HEIGHT = 0.4, 0.2, 1.4


@pytest.fixture(scope="module")
def grid():
    return build_grid(two_rooms(door_width=0.9, table=True), (0.6, 1.4), STEP, RADIUS, HEIGHT, 4, 0.0)


def draws(motion, action, n, seed=0, theta=0.0):
    rng = np.random.default_rng(seed)
    return np.array([motion.command(action, rng, theta) for _ in range(n)])


@pytest.mark.parametrize("name", ["gaussian", "robot"])
def test_each_models_draws_have_its_means_and_spreads(grid, name):
    model = noise_model(name)
    motion = Motion(grid, STEP, 90.0, name)
    metres, radians = (STEP, math.pi / 2) if model.relative else (1.0, 1.0)
    n = 20_000
    forward, left, right = draws(motion, FORWARD, n), draws(motion, LEFT, n, 1), draws(motion, RIGHT, n, 2)
    # A normal truncated at 3 σ keeps 98.6 % of its variance: σ of the draws ≈ 0.987 σ.
    for column, expected, g in [(forward[:, 0] - STEP, None, model.forward_along),
                                (forward[:, 1], None, model.forward_across), (forward[:, 2], None, model.forward_turn),
                                (left[:, 2] - math.pi / 2, None, model.turn_angle),
                                (-right[:, 2] - math.pi / 2, None, model.turn_angle),
                                (left[:, 0], None, model.turn_along), (left[:, 1], None, model.turn_across)]:
        scale = radians if g in (model.forward_turn, model.turn_angle) else metres
        sigma, mean = g.sigma * scale, g.mean * scale
        assert abs(column.mean() - mean) <= 4 * sigma / math.sqrt(n) + 1e-12
        assert column.std() == pytest.approx(0.987 * sigma, rel=0.03, abs=1e-12)
        assert np.all(np.abs(column - mean) <= TRUNCATE * sigma + 1e-12)
    assert forward[:, 0].min() >= LEAST * STEP - 1e-12 and left[:, 2].min() >= LEAST * math.pi / 2 - 1e-12


def test_the_multiplier_scales_the_noise_and_zero_is_exact(grid):
    one, two = draws(Motion(grid, STEP, 90.0, "robot", 1.0), FORWARD, 5000), draws(
        Motion(grid, STEP, 90.0, "robot", 2.0), FORWARD, 5000)
    assert two[:, 1].std() == pytest.approx(2 * one[:, 1].std(), rel=0.08)
    zero = draws(Motion(grid, STEP, 90.0, "robot", 0.0), FORWARD, 10)
    assert np.all(zero == [STEP, 0.0, 0.0])


def test_without_noise_a_walk_visits_exactly_the_lattices_poses(grid):
    motion, rng = Motion(grid, STEP, 90.0, "none"), np.random.default_rng(3)
    pose_index = int(grid.cell_index()[(0, 0)] * 4)
    pose = tuple(grid.pose_xyt(pose_index))
    for _ in range(3000):
        allowed = [a for a in (FORWARD, LEFT, RIGHT) if grid.next_pose[pose_index, a] >= 0]
        action = int(rng.choice(allowed))
        step = motion.move(pose, action, rng)
        pose_index = int(grid.next_pose[pose_index, action])
        assert step.pose == tuple(grid.pose_xyt(pose_index)) and not step.hit  # bit for bit, no drift
        assert step.odometry == step.moved
        pose = step.pose


def test_a_move_into_a_wall_stops_at_contact_and_counts_a_hit(grid):
    motion, rng = Motion(grid, STEP, 90.0, "none"), np.random.default_rng(0)
    # Room A's west wall and its poster end at x = 0.06: at x = 0.4 facing west, the 0.2 m disc touches them at
    # x = 0.26 (the raster is conservative by a pixel or two of 2 cm).
    step = motion.move((0.4, 1.4, math.pi), FORWARD, rng)
    assert step.hit and 0.26 <= step.pose[0] <= 0.30 and step.pose[1] == pytest.approx(1.4)
    assert step.moved[0] == pytest.approx(0.4 - step.pose[0]) and step.moved[1] == pytest.approx(0.0, abs=1e-9)
    # Against the wall already: a forward moves nothing and still counts a hit; a turn never does.
    again = motion.move(step.pose, FORWARD, rng)
    assert again.hit and again.pose[:2] == pytest.approx(step.pose[:2], abs=RASTER_TOL)
    assert not motion.move(step.pose, LEFT, rng).hit


RASTER_TOL = 0.021


@pytest.mark.parametrize("name, k", [("gaussian", 1.0), ("robot", 1.0), ("robot", 2.0)])
def test_under_noise_the_odometry_reads_a_forward_at_contact_as_blocked_and_no_free_move_so(grid, name, k):
    """`--after-hit turn` under continuous motion: the mask's rule (distnav_runtime.rules.blocked_forward) sees
    the wheels' reading. A forward from contact makes nothing (no sliding), so its odometry is zero — its error
    is a share of the distance made — and almost every such forward reads as blocked; a turn or a forward that
    moved never does (the wheels read at least a twentieth of the step or of the turn)."""
    from distnav_runtime.rules import blocked_forward

    motion, rng = Motion(grid, STEP, 90.0, name, k), np.random.default_rng(5)
    at_contact, moved = [], []
    for _ in range(300):
        first = motion.move((0.4, 1.4, math.pi), FORWARD, rng)  # into room A's west wall, to contact
        while not first.hit:
            first = motion.move(first.pose, FORWARD, rng)
        again = motion.move(first.pose, FORWARD, rng)
        at_contact.append(again.odometry)
        for action in (LEFT, RIGHT):
            moved.append(motion.move(first.pose, action, rng).odometry)
        moved.append(motion.move((1.2, 1.4, 0.0), FORWARD, rng).odometry)  # open floor ahead
    blocked = blocked_forward(np.array(at_contact), np.ones(len(at_contact), bool))
    # The few that do not: a forward at contact whose slip across (σ 7 cm a command at ×1) carried the robot along
    # the wall — it moved, and its next forward reads as blocked.
    assert blocked.mean() >= 0.9, blocked.mean()
    assert not blocked_forward(np.array(moved), np.ones(len(moved), bool)).any()


def test_long_noisy_walks_never_stand_inside_an_obstacle(grid):
    for name, k in [("gaussian", 2.0), ("robot", 1.0), ("robot", 2.0)]:
        motion, rng = Motion(grid, STEP, 90.0, name, k), np.random.default_rng(7)
        pose = (0.6, 1.4, 0.0)
        hits = 0
        for _ in range(2000):
            step = motion.move(pose, int(rng.choice(3, p=[0.6, 0.2, 0.2])), rng)
            assert grid.point_is_free(np.array(step.pose[:2])), (name, k, step.pose)
            assert 0.0 <= step.pose[2] < 2 * math.pi
            hits += step.hit
            pose = step.pose
        assert hits > 0  # a 6 × 3 m floor with a table: a random walk meets its walls


def test_the_same_seed_walks_the_same_walk(grid):
    def walk(seed):
        motion, rng = Motion(grid, STEP, 90.0, "robot"), np.random.default_rng(seed)
        pose, out = (0.6, 1.4, 0.0), []
        for action in [0, 0, 1, 0, 2, 0, 0, 1, 1, 0] * 10:
            step = motion.move(pose, action, rng)
            out.append((step.pose, step.odometry))
            pose = step.pose
        return out

    assert walk(5) == walk(5) and walk(5) != walk(6)


def test_dead_reckoning_from_odometry_stays_within_the_odometrys_noise(grid):
    medians = {}
    for name in ("gaussian", "robot"):
        motion, rng = Motion(grid, STEP, 90.0, name), np.random.default_rng(11)
        errors, exact, seen = [], [], []
        for _ in range(200):  # 200 walks of 20 commands
            pose = believed = perfect = wheels = (0.6, 1.4, 0.0)
            for _ in range(20):
                action = int(rng.choice(3, p=[0.6, 0.2, 0.2]))
                step = motion.move(pose, action, rng)
                believed, perfect = dead_reckon(believed, step.odometry), dead_reckon(perfect, step.moved)
                # What the wheels can see, read exactly: a forward's distance and the heading change, no slip.
                wheels = dead_reckon(wheels, (step.moved[0] if action == FORWARD else 0.0, 0.0, step.moved[2]))
                pose = step.pose
            errors.append(math.hypot(believed[0] - pose[0], believed[1] - pose[1]))
            exact.append(math.hypot(perfect[0] - pose[0], perfect[1] - pose[1]))
            seen.append(math.hypot(believed[0] - wheels[0], believed[1] - wheels[1]))
        assert max(exact) < 1e-9  # the true motion, integrated, is the walk
        # The odometry is what the wheels see, within its own noise (σ 1–2 % of ~5 m driven, and the heading's).
        assert float(np.median(seen)) < 0.1, (name, np.median(seen))
        medians[name] = float(np.median(errors))
    # Dead reckoning drifts by the slip the wheels cannot see: a little under RoboTHOR's σ, a lot under LoCoBot's.
    assert 0.0 < medians["gaussian"] < 0.05 < medians["robot"], medians


def test_a_continuous_pose_reads_as_the_nearest_lattice_pose_it_can_see(grid):
    cell = grid.cell_index()[(0, 0)]
    assert nearest_pose(grid, (0.6 + 0.15, 1.4 - 0.1, math.radians(40))) == cell * 4 + 0
    assert nearest_pose(grid, (0.6, 1.4, math.radians(50))) == cell * 4 + 1
    # Beside the dividing wall (x = 3): the nearest cell across it is nearer, the one on this side is chosen.
    x, y = 2.74, 0.6
    index = nearest_pose(grid, (x, y, 0.0))
    cx, cy = grid.positions[index // 4]
    assert cx < 3.0


def test_bad_motion_options_are_refused_in_one_line():
    for args, needle in [(("walk", "none", 1.0), "motion: 'walk' is not one of"),
                         (("continuous", "loud", 1.0), "actuation_noise: 'loud' is not one of"),
                         (("continuous", "robot", -1.0), "noise_multiplier: must be a finite number"),
                         (("continuous", "robot", float("nan")), "noise_multiplier"),
                         (("continuous", "robot", float("inf")), "noise_multiplier"),
                         (("lattice", "gaussian", 1.0), "needs motion 'continuous'")]:
        with pytest.raises(ConfigError, match=needle.replace("(", r"\(")):
            check_motion(*args)
    check_motion("continuous", "robot", 0.5)
    assert set(NOISE_MODELS) == {"none", "gaussian", "robot"}


# ---------------------------------------------------------------------------------------------------- the env
@pytest.fixture(scope="module")
def task_path(tmp_path_factory, cache_dir):
    from scenes import write_task

    return write_task(tmp_path_factory.mktemp("motion"), two_rooms(table=True))


def test_without_noise_the_continuous_env_walks_the_lattices_episode(task_path):
    from conftest import oracle_episode
    from distnav.env import NavEnv

    lattice, continuous = NavEnv(task_path, start="random"), NavEnv(task_path, start="random", motion="continuous")
    for seed in range(3):
        a, _ = lattice.reset(seed=seed)
        b, _ = continuous.reset(seed=seed)
        steps_a, steps_b = oracle_episode(lattice), oracle_episode(continuous)
        assert [s[4]["pose_index"] for s in steps_a] == [s[4]["pose_index"] for s in steps_b]
        assert [s[4]["pose"] for s in steps_a] == [s[4]["pose"] for s in steps_b]
        assert [s[1] for s in steps_a] == [s[1] for s in steps_b] and steps_b[-1][4]["is_success"]
        assert all(np.array_equal(x[0]["last_action"], y[0]["last_action"]) for x, y in zip(steps_a, steps_b))
    lattice.close(), continuous.close()


def test_under_noise_the_robot_believes_what_its_odometry_says_and_info_keeps_the_true_pose(task_path):
    import gymnasium as gym

    import distnav  # noqa: F401  (registers the envs)
    from distnav.env import NavEnv

    env = gym.make("distnav/Nav-v0", task=str(task_path), motion="continuous", actuation_noise="robot",
                   noise_multiplier=1.0, max_episode_steps=200)
    obs, info = env.reset(seed=4, options={"pose": (0.7, 1.3, 0.3)})
    assert info["pose"] == pytest.approx((0.7, 1.3, 0.3)) and info["pose_estimate"] == info["pose"]
    believed = np.array(info["pose"], np.float64)
    rng, apart = np.random.default_rng(0), []
    for _ in range(150):
        obs, _, terminated, truncated, info = env.step(int(rng.choice(3, p=[0.6, 0.2, 0.2])))
        believed = np.array(dead_reckon(tuple(believed), tuple(obs["last_action"].astype(np.float64))))
        # The env's belief is the odometry (the last_action observation) integrated from the start.
        assert np.allclose(info["pose_estimate"][:2], believed[:2], atol=1e-4)
        apart.append(math.hypot(info["pose"][0] - info["pose_estimate"][0], info["pose"][1] - info["pose_estimate"][1]))
        assert env.unwrapped.grid.point_is_free(np.array(info["pose"][:2]))
        if terminated or truncated:
            break
    assert max(apart) > 0.0  # the odometry's own noise: the belief drifts from the truth
    # The view and the bookkeeping are the lattice pose the true pose reads as.
    assert info["pose_index"] == nearest_pose(env.unwrapped.grid, info["pose"])
    env.close()
    # On the lattice the belief is the pose.
    lattice = NavEnv(task_path)
    _, info = lattice.reset(seed=0)
    assert info["pose_estimate"] == info["pose"]
    lattice.close()


def test_bad_motion_options_exit_2_in_one_line(task_path):
    from conftest import assert_error

    base = ["train", "--task", task_path, "--max-frames", "10", "--out", str(task_path.parent / "never")]
    assert_error([*base, "--actuation-noise", "gaussian"], "actuation_noise", "needs motion 'continuous'")
    assert_error([*base, "--motion", "continuous", "--noise-multiplier", "nan"], "noise_multiplier")
    assert_error([*base, "--motion", "continuous", "--noise-multiplier", "-0.5"], "noise_multiplier")
    assert not (task_path.parent / "never").exists()
    from distnav.env import NavEnv

    with pytest.raises(ConfigError, match="actuation_noise"):
        NavEnv(task_path, actuation_noise="robot")
    with pytest.raises(ConfigError, match="not on free floor"):
        NavEnv(task_path, motion="continuous").reset(options={"pose": (0.05, 1.4, 0.0)})


def test_a_run_under_noisy_continuous_motion_gives_its_workers_that_robot_and_says_so(task_path):
    """What `distnav train --motion continuous --actuation-noise gaussian --noise-multiplier 0.5` configures: its
    workers' envs move so (distnav.train.worker.make_envs), and its train_options (each evaluation row's record)
    name it. (A run end to end under noise: the CLI's bad-input test and test_evaluate_cli's noisy evaluation.)"""
    import time

    from distnav.config import load_task
    from distnav.train.worker import WorkerSpec, make_envs
    from distnav.train_config import profile_config, train_options

    cfg = profile_config("shaped", task=str(task_path), motion="continuous", actuation_noise="gaussian",
                         noise_multiplier=0.5, envs_per_worker=2)
    cfg.validate()
    task = load_task(str(task_path))
    envs = make_envs(WorkerSpec(0, "room_a", 0, "room_a", task, cfg, time.time()))
    try:
        assert all(env.continuous and env._motion is not None for env in envs)
        assert envs[0]._motion.noise.name == "gaussian" and envs[0]._motion.multiplier == 0.5
        _, info = envs[0].reset(seed=0)
        _, _, _, _, info = envs[0].step(0)
        assert "pose_estimate" in info  # what the worker's heads read (distnav.train.rollout._pose)
    finally:
        for env in envs:
            env.close()
    options = train_options(cfg)
    assert {"--motion continuous", "--actuation-noise gaussian", "--noise-multiplier 0.5"} <= set(options)


def test_without_the_cache_the_camera_renders_where_the_robot_truly_stands(task_path):
    from distnav.env import NavEnv

    live = NavEnv(task_path, motion="continuous", actuation_noise="gaussian", cache=False)
    obs, info = live.reset(seed=0, options={"pose": (0.75, 1.3, 0.3)})
    renderer = live._renderer  # one OpenGL context a process: the env's own
    try:
        assert np.array_equal(obs["image"], live.world.render_pose(renderer, 0.75, 1.3, 0.3))
        lattice_view = live.world.render_pose(renderer, *live.world.poses_xyt[info["pose_index"]])
        assert not np.array_equal(obs["image"], lattice_view)  # not the nearest lattice pose's view
    finally:
        live.close()


def test_a_run_trains_under_noisy_continuous_motion(task_path, tmp_path):
    from conftest import TINY_TRAIN, run
    from distnav.runs import read_run_config

    out = tmp_path / "noisy"
    code, output = run("train", "--task", task_path, "--out", out, "--motion", "continuous", "--actuation-noise",
                       "robot", "--handoff-episodes", "0", *TINY_TRAIN)
    assert code == 0, output
    cfg, _, _ = read_run_config(out)
    assert (cfg.motion, cfg.actuation_noise) == ("continuous", "robot")
