"""experiments/relocalisation.py: a sweep of the relocaliser's settings walks once and replays each setting, and
gives each the numbers a run of that setting alone gives."""

from __future__ import annotations

import json

import pytest

from experiments import relocalisation


@pytest.fixture(scope="module")
def any_run(distinct_anygoal):
    return distinct_anygoal[1]


def test_a_sweep_replays_each_setting_over_the_same_walks(any_run, tmp_path):
    common = ["--run", str(any_run), "--noise", "robot", "--walks", "2", "--steps", "30"]
    assert relocalisation.main([*common, "--heading-weight", "0", "0.5", "--weight", "0.8",
                                "--out", str(tmp_path / "sweep.json")]) == 0
    assert relocalisation.main([*common, "--heading-weight", "0.5", "--weight", "0.8",
                                "--out", str(tmp_path / "one.json")]) == 0
    sweep = json.loads((tmp_path / "sweep.json").read_text())["sweep"]
    one = json.loads((tmp_path / "one.json").read_text())
    assert [entry["relocalise"]["heading_weight"] for entry in sweep] == [0.0, 0.5]
    assert {entry["relocalise"]["weight"] for entry in sweep} == {0.8}
    # The same walks: dead reckoning alike in both entries; the setting's own numbers as when it ran alone.
    assert sweep[0]["errors"]["dr_m_median_last"] == sweep[1]["errors"]["dr_m_median_last"]
    assert sweep[1]["errors"] == pytest.approx(one["errors"]) and one["relocalise"] == sweep[1]["relocalise"]
    # Heading weight 0 leaves the heading to the wheels: its error is dead reckoning's.
    assert sweep[0]["errors"]["rl_deg_median_last"] == pytest.approx(sweep[0]["errors"]["dr_deg_median_last"])
