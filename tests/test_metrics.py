"""Evaluation metrics as pure functions, and the trial loop on scripted policies with known answers."""

import math

import numpy as np
import pytest

from distnav.nav.evaluate import evaluate
from distnav.nav.metrics import JSON_KEYS, TrialResult, mean_over_successes, selector_accuracy, spl, summarize
from distnav.nav.policies import ConstantPolicy, OraclePolicy, RandomPolicy
from distnav.nav.trials import make_trial_envs, run_trials
from distnav.world.world import World
from scenes import two_rooms, write_task

FORWARD = 0


def trial(success, actions, collisions=0, shortest=10, final=0, selected=None, true=None):
    return TrialResult(success, actions, collisions, shortest, final,
                       selected=None if selected is None else np.asarray(selected),
                       true_regions=np.asarray(true if true is not None else []))


def test_spl_by_hand():
    # Anderson et al. 2018: S_i · l_i / max(p_i, l_i), averaged over all trials.
    assert spl([True, True, False], [10, 10, 10], [10, 20, 5]) == pytest.approx((1.0 + 0.5 + 0.0) / 3)
    assert spl([True], [10], [10]) == 1.0
    # A path shorter than the shortest path cannot happen, but must not push SPL above 1.
    assert spl([True], [10], [8]) == 1.0
    assert math.isnan(spl([], [], []))


def test_spl_in_metres_counts_the_metres_walked_and_needs_them_measured():
    turned = TrialResult(True, 20, 5, 10, 0, shortest_metres=3.2, walked_metres=3.2)  # straight, with turns and bumps
    strayed = TrialResult(True, 20, 0, 10, 0, shortest_metres=3.2, walked_metres=6.4)
    failed = TrialResult(False, 1000, 0, 10, 4, shortest_metres=3.2, walked_metres=1.0)
    s = summarize([turned, strayed, failed])
    assert s["spl"] == pytest.approx((0.5 + 0.5 + 0) / 3)  # in actions the two successes look alike
    assert s["spl_metres"] == pytest.approx((1.0 + 0.5 + 0) / 3)
    assert summarize([turned, trial(True, 20)])["spl_metres"] is None  # a trial without its metres


def test_means_over_successful_trials_only():
    assert mean_over_successes([10, 1000, 30], [True, False, True]) == 20.0
    assert mean_over_successes([10, 20], [False, False]) is None


def test_summary_follows_the_paper_definitions():
    trials = [trial(True, 20, collisions=4, final=0), trial(False, 1000, collisions=900, final=7),
              trial(True, 40, collisions=2, final=0)]
    s = summarize(trials)
    assert set(JSON_KEYS) <= set(s)
    assert s["successes"] == 2 and s["trials"] == 3 and s["success_rate"] == pytest.approx(2 / 3)
    assert s["avg_collisions"] == 3.0 and s["avg_length"] == 30.0  # the failed trial counts for neither
    assert s["spl"] == pytest.approx((10 / 20 + 0 + 10 / 40) / 3)
    assert s["final_distance"] == pytest.approx(7 / 3)
    assert s["selector_accuracy"] is None
    s = summarize([trial(False, 1000)])
    assert s["avg_collisions"] is None and s["avg_length"] is None and s["spl"] == 0.0


def test_selector_accuracy_counts_every_step_of_every_trial():
    a = trial(True, 4, selected=[0, 0, 1, 1], true=[0, 0, 0, 1])
    b = trial(False, 2, selected=[1, 1], true=[1, 1])
    assert selector_accuracy([a, b]) == pytest.approx(5 / 6)


@pytest.fixture(scope="module")
def world(tmp_path_factory):
    return World.load(write_task(tmp_path_factory.mktemp("metrics"), two_rooms(table=True)))


@pytest.fixture(scope="module")
def facing_wall(tmp_path_factory):
    # Start at (0.6, 1.4) facing +y: three forward moves to y = 2.6, then the wall at y = 3.
    task = write_task(tmp_path_factory.mktemp("wall"), two_rooms(table=True), start=(0.6, 1.4, 90.0))
    return World.load(task)


def test_oracle_succeeds_every_time_with_spl_one_and_no_hits(world):
    envs = make_trial_envs(world, 4, max_steps=100)
    results = run_trials(OraclePolicy(envs), envs, trials=10, progress=False)
    s = summarize(results)
    assert s["successes"] == 10 and s["spl"] == 1.0 and s["avg_collisions"] == 0.0
    # The shortest route in actions is a shortest walk here: 3.6 m of forward moves on the 0.4 m lattice.
    assert s["spl_metres"] == 1.0 and results[0].walked_metres == pytest.approx(results[0].shortest_metres)
    assert s["avg_length"] == 12.0 and s["final_distance"] == 0.0  # the task's shortest route
    first = results[0]
    assert first.poses[0] == world.start_pose and world.distances()[first.poses[-1]] == 0
    assert np.array_equal(first.poses, world.shortest_route())


def test_always_forward_into_a_wall_never_succeeds(facing_wall):
    envs = make_trial_envs(facing_wall, 3, max_steps=50)
    results = run_trials(ConstantPolicy(FORWARD), envs, trials=3, progress=False)
    s = summarize(results)
    assert s["successes"] == 0 and s["spl"] == 0.0 and s["avg_length"] is None
    assert all(r.actions == 50 and r.collisions == 47 for r in results)
    assert all(r.walked_metres == pytest.approx(1.2) for r in results)  # the three moves; the 47 bumps walk none
    end = facing_wall.poses_xyt[results[0].poses[-1]]
    assert end[:2] == pytest.approx((0.6, 2.6))
    assert s["final_distance"] == facing_wall.distances()[results[0].poses[-1]]


def test_random_policy_is_reproducible_from_its_seed(world):
    envs = make_trial_envs(world, 5, max_steps=60)
    a = run_trials(RandomPolicy(), envs, trials=5, seed=3, progress=False)
    b = run_trials(RandomPolicy(), envs, trials=5, seed=3, progress=False)
    c = run_trials(RandomPolicy(), envs, trials=5, seed=4, progress=False)
    assert all(np.array_equal(x.poses, y.poses) for x, y in zip(a, b))
    assert not all(np.array_equal(x.poses, y.poses) for x, y in zip(a, c))


def test_evaluate_reports_the_reference_rows(world):
    report = evaluate(world.task, runs=[], trials=6, max_steps=40, batch=4, progress=False)
    assert [r.name for r in report.rows] == ["shortest-path oracle", "uniform random"]
    data = report.to_json()
    oracle = data["references"]["shortest-path oracle"]
    assert oracle["success_rate"] == 1.0 and oracle["spl"] == 1.0 and oracle["trials"] == 6
    table = report.to_markdown()
    assert "| *shortest-path oracle* | 6/6 | 0.00 | 12.00 | 1.000 | 1.000 | 1.000 | 1.000 | 0.0 | N/A |" in table


def test_random_starts_are_seeded_and_the_same_for_every_row(world):
    report = evaluate(world.task, runs=[], trials=12, max_steps=60, batch=5, progress=False, starts="random")
    oracle, rand = (report.row(name).trials for name in ("shortest-path oracle", "uniform random"))
    starts = [r.poses[0] for r in oracle]
    assert starts == [r.poses[0] for r in rand] and len(set(starts)) > 6
    assert all(world.distances()[p] == r.shortest > 0 for p, r in zip(starts, oracle))
    assert report.row("shortest-path oracle").summary["spl"] == 1.0
    again = evaluate(world.task, runs=[], trials=12, max_steps=60, batch=4, progress=False, starts="random",
                     references=True)
    assert [r.poses[0] for r in again.row("shortest-path oracle").trials] == starts  # batch-independent
    assert report.settings["starts"] == "random" and "random starts" in report.to_markdown()
    with pytest.raises(Exception, match="starts"):
        evaluate(world.task, runs=[], trials=2, starts="door", progress=False)


def test_soft_spl_in_metres_is_habitat_labs_and_in_actions_is_named_so():
    from distnav.nav.metrics import TrialResult, soft_spl_metres, summarize

    # A success along 4 m walked in 5 m (0.8); a failure 1 m short of a 2 m goal after walking 2 m: (1 − 1/2)·2/2.
    trials = [TrialResult(True, 20, 0, 10, 0, shortest_metres=4.0, walked_metres=5.0, final_metres=0.0),
              TrialResult(False, 30, 1, 6, 3, shortest_metres=2.0, walked_metres=2.0, final_metres=1.0)]
    assert soft_spl_metres(trials) == pytest.approx((0.8 + 0.5) / 2)
    summary = summarize(trials)
    assert summary["soft_spl_metres"] == pytest.approx(0.65)
    assert summary["soft_spl"] == pytest.approx((10 / 20 + (1 - 3 / 6) * 6 / 30) / 2)  # in actions
    assert soft_spl_metres([TrialResult(True, 1, 0, 1, 0)]) is None  # metres not measured


def test_turns_are_counted_over_the_successful_trials_like_the_hits():
    trials = [TrialResult(True, 5, 1, 3, 0, taken=np.array([0, 1, 0, 2, 0])),
              TrialResult(True, 3, 0, 3, 0, taken=np.array([0, 0, 0])),
              TrialResult(False, 4, 2, 3, 2, taken=np.array([1, 1, 1, 1]))]
    assert summarize(trials)["avg_turns"] == 1.0  # (2 + 0) / 2: the failure's turns do not count
