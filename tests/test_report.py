"""The report's three layers, each alone: load (facts through distnav.runs, the facts cache written only when
asked), claims (pure functions of the loaded facts), render (the prose that restates a setting comes from it)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from distnav import train_config
from distnav.train.runlog import ROLLING
from experiments.report import claims, load, render


# -------------------------------------------------------------------------------------------- claims
def test_a_budget_is_said_from_the_runs_own_record_or_not_at_all():
    assert claims.budget_key({"time_budget": "8m", "max_frames": None}) == "8m"
    assert claims.budget_key({"time_budget": None, "max_frames": 800_000}) == "800,000 frames"
    assert claims.budget_key({"time_budget": "2h", "max_frames": 800_000}) == "2h or 800,000 frames"
    assert claims.budget_key({"time_budget": None, "max_frames": None}) is None
    assert claims.budget_key(None) is None
    # The evaluation row's record (distnav evaluate writes it) wins; else the facts'; else nothing is guessed.
    row = {"run": "r", "budget": {"time_budget": "4m", "max_frames": None, "trained_frames": 10}}
    assert load.budget_record(row, {"budget": "8m"}) == row["budget"]
    assert load.budget_record({"run": "r"}, {"budget": "8m"}) == {"time_budget": "8m", "max_frames": None}
    assert load.budget_record({"run": "r"}, None) is None
    assert load.budget_record({"run": "r"}, {"frames": 5}) is None  # partial facts without a budget


def test_the_budget_sentence_counts_each_budget_and_the_unrecorded():
    assert render.budget_sentence({"8m": ["a", "b"]}) == "Budget 8m of wall-clock training per run"
    assert render.budget_sentence({"800,000 frames": ["a"]}) == "Budget 800,000 frames of training per run"
    mixed = render.budget_sentence({"8m": ["a", "b"], None: ["c"], "4m": ["d"]})
    assert mixed.startswith("Budget per run, from each run's own record")
    assert "4m (1 run), 8m (2 runs), not recorded for 1 run" in mixed


def test_the_rolling_window_is_distnavs_and_old_facts_say_theirs():
    assert load.ROLLING == ROLLING  # one window, one name
    assert claims.window_of({"window": ROLLING}) == ROLLING
    assert claims.window_of({}) == load.WINDOW_BEFORE_RECORDED  # saved before the facts recorded it
    assert claims.windows([{}, {"window": 100}, {}]) == [50, 100]
    success = np.array([0] * 100 + [1] * 100)
    got = load.milestones({"room": {"success": success, "wall_time": np.arange(1.0, 201.0)}})
    assert got["window"] == ROLLING and got["to"]["room"] == [load.episodes_to(success, 0.5, ROLLING),
                                                              load.episodes_to(success, 0.8, ROLLING)]
    assert got["to"]["room"] == [150, 180] and got["minutes_to"]["room"] == [2.5, 3.0]
    assert got["final_success"]["room"] == 1.0


def test_claims_on_training_facts():
    f = {"final_success": {"hall": 0.9, "room": 0.4}, "minutes_to": {"hall": [1.0, 2.0], "room": [3.0, None]},
         "head_frames": {"hall": 300, "room": 100}, "to": {"hall": [10, 20], "room": [30, None]}}
    assert claims.weakest_head(f) == ("room", 0.4) and claims.weakest_head(None) is None
    assert claims.minutes_to_last(f, "hall") == 2.0 and claims.minutes_to_last(f, "attic") is None
    assert claims.frame_share(f, "hall") == 0.75 and claims.frame_share(f, "attic") is None
    assert claims.every_region_by(f) is None  # the room never got there
    assert claims.every_region_by({"minutes_to": {"hall": [1.0, 2.0], "room": [2.0, 4.5]}}) == 4.5
    assert claims.aux_axis([f]) == (claims.PAPER_EPISODES, False)
    assert claims.aux_axis([{"to": {"hall": [10, 200], "room": [5, 60]}}]) == (250, True)
    assert claims.mean_reached([2.0, None, 4.0]) == (3.0, 2, 3)
    assert claims.option_value(["--lr", "3e-4", "--rebalance", "0.9"], "rebalance") == "0.9"
    assert claims.option_value(["--rebalance"], "rebalance") is None


def test_a_gap_in_compute_is_a_claim_of_its_own():
    regional, a3c = [{"run": "r"}], [{"run": "a"}]
    same = {"r": {"machines": [{"cpu": "X"}], "precision": "fp32", "frames": 100},
            "a": {"machines": [{"cpu": "X"}], "precision": "fp32", "frames": 105}}
    assert claims.compute_gap(regional, a3c, same) is None
    gap = claims.compute_gap(regional, a3c, {**same, "a": {**same["a"], "frames": 200}})
    assert gap == {"where": [["X, fp32"], ["X, fp32"]], "frames": [100.0, 200.0]}


def test_a_rebalanced_run_is_paired_with_its_fixed_split_twin():
    parts = {"f": ("shaped", "regional", "1"), "r": ("shaped-rebalance", "regional", "1"),
             "r2": ("shaped-rebalance", "regional", "2")}
    facts = dict.fromkeys(parts, {})
    assert claims.rebalance_pairs(parts, facts, "-rebalance") == [("r", "f")]  # seed 2 has no twin


# -------------------------------------------------------------------------------------------- settings in prose
def test_the_profile_descriptions_are_generated_from_profiles(monkeypatch):
    text = render.profiles_sentence()
    for profile, values in train_config.PROFILES.items():
        assert f"*{profile}*" in text
        for key in values:
            assert key in text
    assert "lr 0.001" in text and "entry_starts 0.25" in text
    monkeypatch.setitem(train_config.PROFILES, "paper", {**train_config.PROFILES["paper"], "lr": 5e-4})
    assert "lr 0.0005" in render.profiles_sentence()  # a changed setting changes the sentence
    assert "25 % in the shaped and sparse profiles, none in the paper profile" in render.entry_starts_sentence()


def test_the_rebalancing_rule_is_the_runs_own_or_its_commands():
    parts = {"f": ("shaped", "regional", "1"), "r": ("shaped-rebalance", "regional", "1")}
    facts = {n: {"episodes": {"hall": 1}, "minutes_to": {"hall": [None, 2.0]}, "head_frames": {"hall": 1},
                 "elapsed_s": 60.0} for n in parts}
    runs = {n: {"successes": 1, "trials": 2, "spl": 0.5} for n in parts}
    from_options = "\n".join(render.rebalance_section(parts, facts, runs, {"shaped-rebalance": ["--rebalance", "0.75"]}))
    assert "`--rebalance 0.75`" in from_options and "reaches 75%" in from_options
    assert "3 updates in 4, distnav train's default" in from_options
    own = {**facts, "r": {**facts["r"], "rebalance": 0.6, "rebalance_home_every": 5}}
    text = "\n".join(render.rebalance_section(parts, own, runs, {"shaped-rebalance": ["--rebalance", "0.75"]}))
    assert "`--rebalance 0.6`" in text and "(4 updates in 5)" in text
    assert "50-episode window" in text  # facts without a window: the one they were measured with
    assert "not recorded" in "\n".join(render.rebalance_section(parts, facts, runs, {}))


def test_the_variant_options_come_from_the_recorded_commands():
    commands = ["python -m experiments.reproduce --tasks 3 --variant rebalance --train-extra '--rebalance 0.8'",
                "python -m experiments.reproduce --tasks 3 --train-extra '--rebalance 0.9' --variant rebalance",
                "python -m experiments.reproduce --tasks 3 --train-extra '--lr 3e-4' --variant lr3e-4"]
    assert load.variant_options(commands, "rebalance") == ["--rebalance", "0.9"]  # the last that trained it
    assert load.variant_options(commands, "auto-regions") == []


# -------------------------------------------------------------------------------------------- load
def test_saved_facts_are_read_without_writing_and_written_only_when_asked(tmp_path):
    results = tmp_path / "results"
    results.mkdir()
    saved = {"runs/gone/task1/shaped/regional-s1": {"frames": 7, "episodes": {"b": 1, "a": 2}, "to": {}}}
    (results / load.FACTS_NAME).write_text(json.dumps(saved))
    before = (results / load.FACTS_NAME).read_text()
    runs = {"regional": {"run": "runs/gone/task1/shaped/regional-s1"}, "other": {"run": "runs/never/x-s1"}}
    known = load.read_facts(results, runs, ["a", "b"])
    assert set(known.by_name) == {"regional"} and known.read == {}
    assert list(known.by_name["regional"]["episodes"]) == ["a", "b"]
    assert known.by_name["regional"]["window"] == load.WINDOW_BEFORE_RECORDED
    assert (results / load.FACTS_NAME).read_text() == before  # reading writes nothing
    load.save_facts(results, {"runs/new/task1/shaped/a3c-s1": {"frames": 9}})
    assert set(json.loads((results / load.FACTS_NAME).read_text())) == {*saved, "runs/new/task1/shaped/a3c-s1"}
    assert load.save_facts(tmp_path / "empty", {}) is None and not (tmp_path / "empty").exists()


def test_a_damaged_episodes_csv_is_an_error_naming_the_file_not_not_reached(tmp_path, monkeypatch):
    from test_reproduce import _fixture_run

    from distnav.config import load_task
    from scenes import distinct_rooms, write_task

    monkeypatch.chdir(tmp_path)
    task = load_task(write_task(tmp_path / "task", distinct_rooms(), name="distinct"))
    run = Path("runs/reproduce/task1/paper/regional-s1")
    _fixture_run(run, task, "regional", {"room_a": [1] * 120, "room_b": [1] * 120}, selector=False)
    with open(run / "episodes.csv", "a") as f:
        f.write("0,room_a,121,oops\n")  # a row cut short by a crash
    facts = load.run_facts(run)
    assert "episodes.csv" in facts["episodes_error"] and "line" in facts["episodes_error"]
    assert facts["to"] == {} and facts["frames"] == 4000
    text = "\n".join(render.training_table({"r": {"run": str(run)}}, {"r": ("paper", "regional", "1")},
                                           {"r": facts}, {str(run): "2m"}))
    assert facts["episodes_error"] in text
    assert "| paper | regional-s1 | 1 | 2m |" in text


# -------------------------------------------------------------------------------------------- the figure
def test_a_panel_title_names_the_run_short_and_wraps():
    from distnav.nav.figures import TITLE_WIDTH, short_name

    assert short_name("runs/reproduce/task3/shaped-rebalance/regional-noaux-s1") == "shaped-rebalance/regional-noaux-s1"
    assert short_name("shortest-path oracle") == "shortest-path oracle"
    assert TITLE_WIDTH < 100


@pytest.mark.parametrize("selected", [True, False])
def test_the_trajectories_figure_draws_paths_over_faint_regions(tmp_path, selected):
    from matplotlib import pyplot as plt

    from distnav.config import load_task
    from distnav.nav import figures
    from distnav.nav.evaluate import EvaluationReport, EvaluationRow
    from distnav.nav.metrics import TrialResult
    from distnav.world.world import World
    from scenes import distinct_rooms, write_task

    world = World.load(load_task(write_task(tmp_path / "task", distinct_rooms(), name="distinct")))
    route = np.asarray(world.shortest_route())
    picked = world.cell_region[route[:-1] // world.grid.num_headings] if selected else None
    trial = TrialResult(success=True, actions=len(route) - 1, collisions=0, shortest=len(route) - 1,
                        final_distance=0, poses=route, selected=picked)
    name = "runs/reproduce/task1/a-very-long-profile-name-indeed/regional-noaux-s1"
    row = EvaluationRow(name=name, kind="run", summary={"successes": 1, "trials": 1}, trials=[trial], world=world)
    drawn = {}
    real_savefig = plt.Figure.savefig

    def keep(fig, *args, **kwargs):  # the figure as saved: its axes' artists
        drawn["fig"] = fig
        return real_savefig(fig, *args, **kwargs)

    plt.Figure.savefig = keep
    try:
        out = figures.save_plot(EvaluationReport(task="1", settings={}, rows=[row]), tmp_path / "t.png")
    finally:
        plt.Figure.savefig = real_savefig
    assert out.is_file()
    ax = drawn["fig"].axes[0]
    title = ax.get_title()
    assert title.startswith("a-very-long-profile-name-indeed/regional-noaux-s1: 1/1")
    assert all(len(line) <= figures.TITLE_WIDTH for line in title.splitlines())
    images = ax.get_images()
    assert len(images) == 2 and images[1].get_array()[..., 3].max() == pytest.approx(figures.REGION_ALPHA)
    paths = [c for c in ax.collections if c.__class__.__name__ == "LineCollection"]
    assert paths and max(max(c.get_linewidths()) for c in paths) >= 2.0  # bold paths, above the areas
    assert min(c.get_zorder() for c in paths) > images[1].get_zorder()
    # No dense dot per cell: the only scatters are the exits, the start, the goal and the trial's end.
    assert sum(len(c.get_offsets()) for c in ax.collections if c.__class__.__name__ == "PathCollection") < len(
        world.grid.positions)


# -------------------------------------------------------------------------------------------- the distributed study
def test_the_distributed_report_is_its_json_and_facts_rendered():
    """experiments/report/distributed.py renders the committed REPORT.md from the committed task1.json and
    run_facts.json (the runs' folders are on another machine), all but its provenance line."""
    from experiments.distributed import FOLDER, VARIANTS
    from experiments.report import distributed

    rows, trials, _ = distributed.load(FOLDER, VARIANTS)
    committed = (FOLDER / "REPORT.md").read_text()
    generated = committed.splitlines()[2]
    assert generated.startswith("Generated by `python -m experiments.distributed`")
    assert "\n".join(distributed.render(rows, trials, generated)).rstrip() + "\n" == committed


def test_the_distributed_claims_are_each_variants_mean(tmp_path):
    from experiments.report import distributed

    def entry(run, successes):
        return {"run": run, "successes": successes, "trials": 10, "success_rate": successes / 10, "spl": successes / 20}

    runs = {r: entry(r, s) for r, s in (("runs/distributed/task1/shaped-1rank/regional-s1", 10),
                                        ("runs/distributed/task1/shaped-2ranks-sum/regional-s1", 4),
                                        ("runs/distributed/task1/shaped-2ranks-sum/regional-s2", 8))}
    (tmp_path / "task1.json").write_text(json.dumps({"runs": runs}))
    rows, trials, _ = distributed.load(tmp_path, {"1rank": (1, "–"), "2ranks-sum": (2, "sum")})
    assert trials == [10] and [r.frames for r in rows] == [None] * 3  # no folder, no saved facts: not recorded
    assert [(m.ranks, m.mode, m.seeds) for m in distributed.means(rows)] == [("1", "–", 1), ("2", "sum", 2)]
    assert [m.success for m in distributed.means(rows)] == pytest.approx([1.0, 0.6])
    assert "| 2 | sum | regional-s2 | 8/10 | 0.400 | not recorded |" in distributed.render(rows, trials, "g")
