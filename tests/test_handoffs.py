"""Handoffs: what a route needs of each head (distnav.train.handoffs) — the jobs, the measure on a tiny two-room
run whose door is learnt, the checkpoint kept, the early stop."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from distnav.env import load_world
from distnav.config import load_task
from distnav.runs import RunDir, load_checkpoint, open_run
from distnav.train_config import TrainConfig, profile_config
from distnav.train.handoffs import HandoffWatch, handoff_jobs, handoff_steps, read_handoffs, score, weakest_by_head
from distnav.train.progress import progress_line
from distnav.train.runlog import ROLLING, RunLog
from distnav.train.schedule import choose_head
from distnav.train.trainer import train
from conftest import SMALL_DECODER
from scenes import tiny_two_rooms_task


@pytest.fixture(scope="module")
def task_path(tmp_path_factory):
    return tiny_two_rooms_task(tmp_path_factory.mktemp("tiny2"))


def config(task_path, out, **kw) -> TrainConfig:
    base = dict(task=str(task_path), out=str(out), envs_per_worker=4, n_steps=10, max_episode_steps=40,
                progress_interval=60.0, tensorboard=False, precision="fp32", validate_every=2_000, handoff_episodes=8)
    return profile_config("shaped", **{**base, **kw})


def test_a_routes_handoffs_start_where_the_route_enters_each_region(task_path, tmp_path):
    world = load_world(load_task(str(task_path)))
    jobs = {job.key: job for job in handoff_jobs(world, config(task_path, tmp_path), ["west", "east"], episodes=6)}
    assert list(jobs) == ["west: start → east", "east: west → goal"]
    assert (jobs["west: start → east"].starts == world.start_pose).all()
    assert set(jobs["east: west → goal"].starts) <= set(world.entry_poses("east").tolist())
    assert all(len(job.starts) == 6 for job in jobs.values())
    baseline = handoff_jobs(world, config(task_path, tmp_path, regions="none"), ["all"], episodes=3)
    assert [job.key for job in baseline] == ["all: start → goal"]


def test_an_any_goal_runs_handoffs_are_its_doors_and_cells_inside(task_path, tmp_path):
    world = load_world(load_task(str(task_path)))
    jobs = handoff_jobs(world, config(task_path, tmp_path, goals="any"), ["west", "east"], episodes=16)
    # One door each: from inside the region to it, and from it to cells inside.
    door = world.graph.doors[0].id
    assert [job.key for job in jobs] == [f"west: inside → east (door {door})", "west: east → inside",
                                         f"east: inside → west (door {door})", "east: west → inside"]
    assert set(jobs[1].starts) <= set(world.door_entry_poses(world.region_index("west")).tolist())
    assert all(len(job.starts) == 4 for job in jobs)  # a quarter of the episodes each: one per pair of doors
    # A run that never draws a goal inside a region (inside_share 0) is not held to one.
    doors_only = handoff_jobs(world, config(task_path, tmp_path, goals="any", inside_share=0.0), ["west", "east"], 16)
    assert [job.key for job in doors_only] == [f"west: inside → east (door {door})", f"east: inside → west (door {door})"]


def test_a_handoff_episode_is_capped_at_five_times_its_shortest_path():
    assert handoff_steps(1000, 30) == 150
    assert handoff_steps(1000, 2) == 50  # at least 50
    assert handoff_steps(100, 30) == 100  # never past the episode's own limit


def test_the_score_is_the_weakest_handoff_then_the_mean():
    rates = {"a: x → y": (8, 8), "b: y → goal": (4, 8), "b: start → y": (6, 8)}
    assert score(rates) == (0.5, pytest.approx(0.75))
    assert weakest_by_head(rates, ["a", "b", "c"]) == [1.0, 0.5, -1.0]


def test_a_head_learnt_on_random_starts_but_not_at_its_door_keeps_its_worker():
    rolling, n = [0.95, 0.2], [ROLLING, ROLLING]
    assert choose_head(0, 0, 1, rolling, n, 0.9, 4) == 1  # learnt: lent to head 1
    assert choose_head(0, 0, 1, rolling, n, 0.9, 4, handoff=[0.5, 0.0]) == 0  # its door is not: stays home
    assert choose_head(0, 0, 1, rolling, n, 0.9, 4, handoff=[-1.0, 0.0]) == 1  # not validated yet: the rolling rate


class FakeValidator:
    def __init__(self, results):
        self.results = list(results)

    def run(self, models):
        return self.results.pop(0)

    def close(self):
        pass


def test_the_checkpoint_kept_is_the_best_by_its_validation_and_the_run_stops_when_learnt(task_path, tmp_path):
    cfg = config(task_path, tmp_path, stop_handoffs=0.75, stop_window=2)
    saved, lines = [], []

    def snapshot():
        return f"weights at {frames_now[0]}", {"frames": frames_now[0]}

    frames_now = [0]
    watch = HandoffWatch(tmp_path, cfg, load_world(load_task(str(task_path))), ["west", "east"], 0, snapshot,
                         lambda path, models, counters: saved.append((path.name, models, counters["handoff_score"])),
                         lambda weakest: None, lines.append)
    watch.validator = FakeValidator([
        {"west: start → east": (4, 8), "east: west → goal": (2, 8)},   # 0.25: best so far
        {"west: start → east": (8, 8), "east: west → goal": (6, 8)},   # 0.75: best, stop streak 1
        {"west: start → east": (8, 8), "east: west → goal": (1, 8)},   # 0.125: not kept, streak broken
        {"west: start → east": (6, 8), "east: west → goal": (8, 8)},   # 0.75, mean 0.875: kept, streak 1
        {"west: start → east": (8, 8), "east: west → goal": (6, 8)},   # 0.75, mean 0.875: a tie, kept; streak 2
    ])
    stops = []
    for step in range(1, 6):
        frames_now[0] = step * 2_000
        stops.append(watch.tick(frames_now[0], float(step)))
    assert stops == [False, False, False, False, True]
    assert [models for _, models, _ in saved] == ["weights at 2000", "weights at 4000", "weights at 8000",
                                                  "weights at 10000"]
    assert all(name == "best.pt" for name, _, _ in saved)
    assert watch.best == (0.75, 0.875) and watch.best_frames == 10_000
    assert "every handoff ≥ 75% in 2 validation(s) in a row" in watch.stopped
    rows = read_handoffs(tmp_path)
    assert len(rows) == 10 and rows[0] == {"frames": 2_000, "elapsed_s": 1.0, "head": "west",
                                           "handoff": "start → east", "successes": 4, "episodes": 8}
    assert "weakest per head: west 50% · east 25%; kept as best.pt" in lines[0]
    assert "kept as" not in lines[2]


def test_a_validation_is_due_every_validate_every_frames(task_path, tmp_path):
    cfg = config(task_path, tmp_path, validate_every=5_000)
    watch = HandoffWatch(tmp_path, cfg, load_world(load_task(str(task_path))), ["west", "east"], 12_000,
                         lambda: ("m", {"frames": 0}), lambda *a: None, lambda w: None, lambda line: None)
    watch.validator = FakeValidator([{"west: start → east": (1, 1)}] * 2)
    assert not watch.tick(14_999, 1.0) and watch.last == {}  # a resumed run at 12,000: the next one at 15,000
    watch.tick(15_100, 2.0)
    assert watch.last and watch.next_at == 20_000


def test_the_progress_line_shows_each_heads_weakest_handoff(task_path, tmp_path):
    cfg = config(task_path, tmp_path, max_frames=10_000)
    log = RunLog(None, ["west", "east"], False)
    line = progress_line(5.0, 1_000, 200.0, log, cfg, ["west", "east"], None, {"west": 0.5})
    assert "west 0 ep - door 50%" in line and "east 0 ep -" in line and "east 0 ep - door" not in line


@pytest.mark.slow
def test_a_tiny_two_room_run_learns_its_door_and_keeps_the_best_validated_weights(task_path, tmp_path):
    """The suite's A3C learning test (the paper's update, the auxiliary decoder at 8²): two heads learn their room
    and its door within a frame budget, seen by the handoff validation and by the training episodes."""
    out = tmp_path / "run"
    # One worker serving both rooms in turn: one process, so the same seed learns the same way every time.
    result = train(config(task_path, out, max_frames=40_000, stop_handoffs=0.9, stop_window=2, workers=1, **SMALL_DECODER))
    rows = read_handoffs(out)
    by_frames: dict[int, list[float]] = {}
    for row in rows:
        by_frames.setdefault(row["frames"], []).append(row["successes"] / row["episodes"])
    weakest = [min(rates) for rates in by_frames.values()]
    assert weakest[0] < 0.9, weakest  # the door is not crossed before training...
    # ...and is learnt: the run stopped on its two last periodic validations (the final one, on the weights the
    # stop left, competes for best.pt too)
    assert weakest[-3] >= 0.9 and weakest[-2] >= 0.9, weakest
    assert result.status == "budget" and "every handoff ≥ 90%" in result.reason and result.frames < 40_000
    kept = load_checkpoint(RunDir(out).best)
    assert kept.optimizer is None and tuple(kept.counters["handoff_score"]) == max(
        (min(r), float(np.mean(r))) for r in by_frames.values())
    assert "kept for evaluation" in result.summary() and "door" not in result.summary()
    assert open_run(out).checkpoint.path == RunDir(out).best  # build-db, evaluate, navigate use it
    # The training episodes tell the same story: a random policy mostly runs out of its steps, a learnt one crosses.
    with open(RunDir(out).episodes, newline="") as f:
        success = [int(r["success"]) for r in csv.DictReader(f)]
    assert sum(success[:100]) / 100 < 0.6 and sum(success[-100:]) / 100 >= 0.9, (success[:100], success[-100:])


class PosePolicy:
    """A stand-in for RegionModels that acts from the true pose: the shortest path to each region's route target
    (``oracle``), or turning on the spot."""

    def __init__(self, world, past_exit: bool, oracle: bool):
        self.world, self.past_exit, self.oracle = world, past_exit, oracle

    def initial_hidden(self, n):
        import torch
        return torch.zeros(n, 1), torch.zeros(n, 1)

    def embed(self, images):
        import torch
        return torch.zeros(len(images), 1)

    def act(self, name, embedding, goal, hidden, last_action, pose):
        import torch
        grid, logits = self.world.grid, torch.full((len(pose), 3), -10.0)
        distances = self.world.distances(name, self.past_exit)
        for i, (x, y, theta) in enumerate(pose):
            cell, _ = grid.nearest_cell((x, y))
            index = cell * grid.num_headings + grid.nearest_heading(theta)
            best = min(range(3), key=lambda a: (grid.next_pose[index, a] < 0, distances[grid.next_pose[index, a]]))
            logits[i, best if self.oracle else 1] = 10.0
        return logits, torch.zeros(len(pose)), hidden


def test_the_validator_counts_a_shortest_path_policy_as_crossing_every_handoff_and_a_turner_none(task_path, tmp_path):
    from distnav.train.handoffs import HandoffValidator

    world = load_world(load_task(str(task_path)))
    cfg = config(task_path, tmp_path)
    validator = HandoffValidator(world, cfg, ["west", "east"], episodes=5)
    try:
        assert validator.run(PosePolicy(world, True, oracle=True)) == {"west: start → east": (5, 5),
                                                                        "east: west → goal": (5, 5)}
        assert validator.run(PosePolicy(world, True, oracle=False)) == {"west: start → east": (0, 5),
                                                                         "east: west → goal": (0, 5)}
    finally:
        validator.close()


def test_train_options_are_what_a_run_set_beyond_the_defaults_of_its_profile_and_goals():
    from distnav.train_config import train_options

    assert train_options(profile_config("shaped")) == []
    assert train_options(profile_config("sparse")) == []  # the profile is said apart (the record's 'profile')
    assert train_options(profile_config("sparse", rebalance=0.9, stop_handoffs=0.9)) == ["--rebalance 0.9",
                                                                                         "--stop-handoffs 0.9"]
    assert train_options(profile_config("shaped", goals="any")) == []  # no decoder: the any-goal default
    assert train_options(profile_config("shaped", goals="any", **{"model.aux": True})) == ["--aux"]
    # An any-goal run learns with PPO at SB3's settings by default; A3C is named, and brings back its own defaults.
    assert train_options(profile_config("shaped", goals="any", algo="a3c")) == ["--algo a3c"]
    assert train_options(profile_config("shaped", goals="any", n_steps=64)) == ["--n-steps 64"]
    assert train_options(profile_config("shaped", algo="ppo")) == ["--algo ppo"]  # a route run's default is A3C
    assert train_options(profile_config("shaped", seed=5, max_frames=10, precision="fp32")) == []
    assert train_options(profile_config("shaped", **{"model.goal_frame": "robot"})) == ["--goal-frame robot",
                                                                                       "--goal-format polar"]
    assert train_options(profile_config("shaped", **{"model.embedding_dim": 64})) == ["model.embedding_dim=64"]
    assert train_options(profile_config("sparse", **{"model.decoder_resolution": 8})) == ["--decoder-resolution 8"]
