"""experiments.dithering: a success's turns, reversals and double turns, counted by hand."""

from __future__ import annotations

from types import SimpleNamespace

from distnav.world.grid import FORWARD as F, LEFT as L, RIGHT as R
from experiments.dithering import per_success, render, turn_counts


def test_turns_reversals_and_double_turns_of_one_trial():
    # 12 actions: L R (a reversal) F F L L L (two same-way pairs: a 270° turn for a 90° one) F F F R F.
    taken = [L, R, F, F, L, L, L, F, F, F, R, F]
    assert turn_counts(taken) == {"turns": 6, "turns_first10": 5, "turns_last10": 4, "left": 4, "right": 2,
                                  "reversals": 1, "double_turns": 2, "excess_turns": 4, "three_for_one": 1,
                                  "one_move_apart": 0, "switches": None, "turns_after_switch": None,
                                  "turns_off_region": None, "repeat_hits": None}
    # LR nets nothing (2 beyond it), LLL nets one right (2 beyond), the last R is what it nets.


def test_runs_of_turns_beyond_their_net_rotation_and_zigzags():
    # L F R F L: three single turns one move apart (a zig-zag); L L is a turn round, nothing beyond it;
    # R R R R a whole spin (4 beyond); R R R is three for one left (2 beyond).
    assert turn_counts([L, F, R, F, L])["one_move_apart"] == 2
    counts = turn_counts([L, L, F, F, R, R, R, R, F, F, R, R, R, F])
    assert counts["excess_turns"] == 6 and counts["three_for_one"] == 1 and counts["one_move_apart"] == 0


def test_hits_right_after_a_hit():
    # F hits (pose 5 stays 5), F hits again, F hits a third time, L turns (pose 6), F moves, F hits, F hits.
    taken = [F, F, F, L, F, F, F]
    poses = [5, 5, 5, 5, 6, 9, 9, 9]
    assert turn_counts(taken, poses=poses)["repeat_hits"] == 3  # the second and third at 5, the second at 9


def test_turns_after_a_head_switch_and_off_the_heads_region():
    taken = [F, F, L, L, F, F, F, F, F, F, R, F]
    selected = [0, 0, 1, 1, 1, 1, 1, 1, 0, 0, 0, 0]  # switches at action 2 (0 → 1) and at action 8 (1 → 0)
    where = [0, 0, 0, 1, 1, 1, 1, 1, 1, 1, 0, 0]  # the robot crossed at 3 and back at 10
    counts = turn_counts(taken, selected, where)
    # The turns at 2 and 3 lie within 5 actions of the switch at 2; the one at 10 within 5 of the switch at 8.
    assert counts["switches"] == 2 and counts["turns_after_switch"] == 3
    assert counts["turns_off_region"] == 1  # at action 2 the head of region 1 turned in region 0


def test_only_successes_count_and_a_run_without_one_renders_dashes():
    trials = [SimpleNamespace(success=True, taken=[L, F]), SimpleNamespace(success=True, taken=[F, F, F, R]),
              SimpleNamespace(success=False, taken=[L] * 50)]
    assert per_success(trials)["turns"] == 1.0 and per_success(trials)["left"] == 0.5
    assert per_success(trials)["switches"] is None  # no selector: the oracle's row
    none = per_success([SimpleNamespace(success=False, taken=[L])])
    assert set(none.values()) == {None}
    row = {"run": "r", "resolution": 32, "trials": 1, "successes": 0, "spl": 0.0, "spl_metres": 0.0,
           "avg_length": None, "avg_turns": None, "avg_collisions": None, "per_success": none,
           "train_options": [], "frames": 100}
    table = render({"rows": [row]})
    assert table.splitlines()[2].startswith("| r | 32² | defaults | 100 | 0/1 | 0.000 | 0.000 | – |")


def test_the_committed_tables_are_their_jsons_rendered(tmp_path):
    import json
    import shutil
    from pathlib import Path

    from experiments.dithering import write_table

    results = Path(__file__).resolve().parents[1] / "experiments" / "results" / "dithering"
    for committed in sorted(results.glob("*.json")):
        copy = tmp_path / committed.name
        shutil.copyfile(committed, copy)
        assert write_table(copy, json.loads(copy.read_text())).read_text() == committed.with_suffix(".md").read_text()
