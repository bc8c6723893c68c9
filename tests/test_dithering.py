"""experiments.dithering: a success's turns, reversals and double turns, counted by hand."""

from __future__ import annotations

from types import SimpleNamespace

from distnav.world.grid import FORWARD as F, LEFT as L, RIGHT as R
from experiments.dithering import per_success, render, turn_counts


def test_turns_reversals_and_double_turns_of_one_trial():
    # 12 actions: L R (a reversal) F F L L L (two same-way pairs: a 270° turn for a 90° one) F F F R F.
    taken = [L, R, F, F, L, L, L, F, F, F, R, F]
    assert turn_counts(taken) == {"turns": 6, "turns_first10": 5, "turns_last10": 4, "left": 4, "right": 2,
                                  "reversals": 1, "double_turns": 2}


def test_only_successes_count_and_a_run_without_one_renders_dashes():
    trials = [SimpleNamespace(success=True, taken=[L, F]), SimpleNamespace(success=True, taken=[F, F, F, R]),
              SimpleNamespace(success=False, taken=[L] * 50)]
    assert per_success(trials)["turns"] == 1.0 and per_success(trials)["left"] == 0.5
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
