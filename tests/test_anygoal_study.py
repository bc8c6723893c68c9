"""experiments.anygoal: its evaluate stage (runs kept when evaluated with their checkpoint and selector; greedy
actions into their own files) and the report written from those files."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from distnav.nav.settings import EvaluationSettings
from experiments import anygoal, reproduce
from experiments.report import anygoal as anygoal_report


def _row(run: str, success: float) -> dict:
    return {"run": run, "trials": 500, "successes": round(500 * success), "success_rate": success, "spl": 0.5,
            "soft_spl": 0.6, "final_distance": 1.0, "avg_collisions": 2.0,
            "budget": {"time_budget": "90m", "trained_frames": 1000, "trained_s": 5400},
            "by_doors": {"0": {"success_rate": success, "trials": 3}}}


@pytest.fixture
def study(tmp_path, monkeypatch):
    """experiments.anygoal on a folder of its own, `distnav` faked: → (runs, the calls made, the results folder)."""
    monkeypatch.setattr(anygoal, "RUNS", tmp_path / "runs")
    monkeypatch.setattr(anygoal_report, "RESULTS", tmp_path / "results")
    (tmp_path / "results").mkdir()
    runs = [tmp_path / "runs" / "task3" / "shaped" / name for name in ("regional-any-polar-s1", "a3c-any-polar-s1")]
    for run in runs:
        run.mkdir(parents=True)
        (run / "checkpoint.pt").write_bytes(b"weights of " + run.name.encode())
    asked = []

    def fake_distnav(*args):  # what `distnav episodes` and `distnav evaluate --json` write
        if args[0] == "episodes":
            Path(args[args.index("--out") + 1]).parent.mkdir(parents=True, exist_ok=True)
            Path(args[args.index("--out") + 1]).write_bytes(b"episodes")
            return
        named = [args[i + 1] for i, a in enumerate(args) if a == "--run"]
        asked.append(args)
        episodes = args[args.index("--episodes") + 1] if "--episodes" in args else None
        temperature = float(args[args.index("--temperature") + 1]) if "--temperature" in args else 1.0
        after_hit = args[args.index("--after-hit") + 1] if "--after-hit" in args else None
        settings = EvaluationSettings(trials=500 if episodes else 100, episodes=episodes,
                                      sample="--greedy" not in args, temperature=temperature,
                                      after_hit=after_hit).recorded()
        rows = {run: _row(run, len(asked) / 10) for run in named}
        Path(args[args.index("--json") + 1]).write_text(json.dumps({"settings": settings, "runs": rows}))

    monkeypatch.setattr(anygoal, "distnav", fake_distnav)
    monkeypatch.setattr(reproduce, "distnav", fake_distnav)
    monkeypatch.setattr(anygoal, "evaluated_runs", lambda task, profile, args: runs)
    return runs, asked, tmp_path / "results"


def test_the_evaluate_stage_keeps_runs_evaluated_with_their_checkpoint_and_puts_greedy_apart(study):
    runs, asked, results = study
    sampled, greedy = anygoal.parse_args([]), anygoal.parse_args(["--greedy"])
    anygoal.evaluate("3", "shaped", sampled)
    assert [("--episodes" in a, "--greedy" in a) for a in asked] == [(True, False), (False, False)]
    anygoal.evaluate("3", "shaped", sampled)  # nothing changed: nothing evaluated again
    assert len(asked) == 2
    anygoal.evaluate("3", "shaped", greedy)  # greedy actions: their own files, every run
    assert [("--episodes" in a, "--greedy" in a, "--no-references" in a) for a in asked[2:]] == [
        (True, True, True), (False, True, True)]
    assert sorted(p.name for p in results.iterdir()) == ["task3-episodes-greedy.json", "task3-episodes.json",
                                                        "task3-route-greedy.json", "task3-route.json"]
    (runs[0] / "checkpoint.pt").write_bytes(b"trained on")  # a new checkpoint: that run again, alone
    anygoal.evaluate("3", "shaped", sampled)
    assert [[a[i + 1] for i, x in enumerate(a) if x == "--run"] for a in asked[4:]] == [[str(runs[0])]] * 2
    rows = json.loads((results / "task3-episodes.json").read_text())["runs"]
    assert rows[str(runs[0])]["success_rate"] == 0.5 and rows[str(runs[1])]["success_rate"] == 0.1
    assert rows[str(runs[0])]["fingerprint"] == reproduce.fingerprint(runs[0])


def test_again_evaluates_the_invocations_own_run_anew_and_keeps_the_others(study):
    runs, asked, results = study
    anygoal.evaluate("3", "shaped", anygoal.parse_args(["--methods", "regional"]))
    assert len(asked) == 2  # both rows written (episodes, route)
    anygoal.evaluate("3", "shaped", anygoal.parse_args(["--methods", "regional", "--again"]))
    assert [[a[i + 1] for i, x in enumerate(a) if x == "--run"] for a in asked[2:]] == [[str(runs[0])]] * 2
    rows = json.loads((results / "task3-episodes.json").read_text())["runs"]
    assert list(rows) == [str(runs[0]), str(runs[1])] and rows[str(runs[0])]["success_rate"] == 0.3


def test_the_report_has_a_table_for_each_kind_of_actions(study):
    runs, _, results = study
    anygoal.evaluate("3", "shaped", anygoal.parse_args([]))
    anygoal.evaluate("3", "shaped", anygoal.parse_args(["--greedy"]))
    anygoal.evaluate("3", "shaped", anygoal.parse_args(["--temperature", "0.7", "--after-hit", "turn"]))
    assert (results / "task3-episodes-t0.7-turn.json").is_file() and (results / "task3-route-t0.7-turn.json").is_file()
    text = anygoal_report.render(anygoal_report.load_results(results))
    assert text.count("## Task 3") == 1 and text.count("| run | budget |") == 3
    text, tempered = text.split("at temperature 0.7 (`--temperature`), forward masked after a blocked one")
    sampled, greedy = text.split("most likely action")
    assert "actions sampled (seed 0)" in sampled and "`--greedy`" in greedy
    assert f"| {runs[0]} | 90m: 1,000 frames in 90 min | not recorded | 10 % |" in sampled  # the first evaluation's rows
    assert f"| {runs[0]} | 90m: 1,000 frames in 90 min | not recorded | 30 % |" in greedy
    first_row = next(line for line in greedy.splitlines() if line.startswith(f"| {runs[0]} |"))
    assert first_row.endswith("| 40 % |")  # each table's route column from its own actions


def test_the_failures_table_names_regions_most_first_and_the_plans_job_where_recorded():
    runs = {"any": {"trials": 10, "successes": 4, "failed_in": {"hall": 1, "lobby": 5},
                    "failed_at": {"hall": {"the goal": 1}, "lobby": {"door 3 → hall": 4, "the goal": 1}}},
            "route": {"trials": 10, "successes": 9, "failed_in": {"lobby": 1}},
            "perfect": {"trials": 10, "successes": 10, "failed_in": {}, "failed_at": {}}}
    lines = anygoal_report.failures_table(runs)
    assert lines[-4:] == ["|---|---|---|",
                          "| any | 6 | lobby 5 (door 3 → hall: 4, the goal: 1); hall 1 (the goal: 1) |",
                          "| route | 1 | lobby 1 |", ""]
    regions = {f"r{i}": i + 1 for i in range(anygoal_report.STOPPED_IN)} | {"r_": 1}
    many = {"run": {"trials": 20, "successes": 4, "failed_in": regions}}
    assert anygoal_report.failures_table(many)[-2].endswith("; elsewhere 1 |")
    assert anygoal_report.failures_table({"perfect": runs["perfect"]}) == []


def test_a_stray_file_among_the_results_is_named(tmp_path, capsys):
    (tmp_path / "task3-episodes-old.json").write_text("{}")
    with pytest.raises(SystemExit) as stopped:
        anygoal_report.load_results(tmp_path)
    assert stopped.value.code == 2
    assert capsys.readouterr().err == (f"{tmp_path / 'task3-episodes-old.json'}: not a results file of "
                                       "experiments.anygoal (task<T>-<kind>[-greedy].json)\n")


def test_the_train_stage_keeps_a_finished_run_resumes_a_stopped_one_and_starts_a_new_one(tmp_path, monkeypatch):
    monkeypatch.setattr(anygoal, "RUNS", tmp_path)
    asked = []
    monkeypatch.setattr(reproduce, "distnav", lambda *args: asked.append(args))
    args = anygoal.parse_args(["--tasks", "3", "--budget", "90m"])
    for done, expected in ((5400.0, None), (1200.0, "--resume"), (None, "--task")):
        monkeypatch.setattr(reproduce, "trained_seconds", lambda run: done)
        asked.clear()
        out = anygoal.train("3", "shaped", "regional", args)
        assert out == tmp_path / "task3" / "shaped" / "regional-any-polar-s1"
        assert [a[1] for a in asked] == ([expected] if expected else [])  # a finished run: no `distnav train`
    assert asked[-1][-1] == "--force"  # a new run: over whatever a start stopped before its first checkpoint left


def test_a_frame_budget_trains_to_that_many_frames_and_its_column_says_so(tmp_path, monkeypatch):
    monkeypatch.setattr(anygoal, "RUNS", tmp_path)
    asked = []
    monkeypatch.setattr(reproduce, "distnav", lambda *args: asked.append(args))
    monkeypatch.setattr(reproduce, "trained_seconds", lambda run: pytest.fail("a frame budget asks for frames"))
    args = anygoal.parse_args(["--tasks", "1", "--budget", "1000000"])
    for done, expected in ((1_000_000, []), (999_040, ["train", "--resume"]), (None, ["train", "--task"])):
        monkeypatch.setattr(reproduce, "trained_frames", lambda run: done)
        asked.clear()
        anygoal.train("1", "shaped", "regional", args)
        assert [list(a[:2]) for a in asked] == ([expected] if expected else [])
        if asked:
            argv = list(asked[-1])
            assert argv[argv.index("--max-frames") + 1] == "1000000" and "--time-budget" not in argv
    budget = {"time_budget": None, "max_frames": 1_000_000, "trained_frames": 1_000_000, "trained_s": 1150}
    assert anygoal_report._budget({"budget": budget}) == "1,000,000 frames in 19 min"
    assert anygoal_report._budget({"budget": {**budget, "time_budget": "8m", "trained_s": 481}}) == \
        "8m: 1,000,000 frames in 8 min"


def test_the_study_names_the_decoder_so_its_rows_keep_their_meaning(tmp_path, monkeypatch):
    monkeypatch.setattr(anygoal, "RUNS", tmp_path)
    monkeypatch.setattr(reproduce, "trained_seconds", lambda run: None)
    asked = []
    monkeypatch.setattr(reproduce, "distnav", lambda *args: asked.append(args))
    for extra, decoder in (([], "--aux"), (["--train-extra=--no-aux --inside-share 0.7", "--variant", "x"], "--no-aux")):
        asked.clear()
        anygoal.train("3", "shaped", "regional", anygoal.parse_args(["--tasks", "3", *extra]))
        argv = asked[-1]
        assert decoder in argv and ({"--aux", "--no-aux"} - {decoder}).isdisjoint(argv)


def test_each_run_says_what_it_trained_on_where_its_record_has_it():
    machine = {"cpu": "AMD EPYC", "cores": 2, "memory_gib": 24, "bf16_engines": False}
    said = anygoal_report._trained_on
    assert said({"machine": machine, "precision": "fp32", "train_options": []}) == "AMD EPYC, fp32; the defaults"
    assert said({"machine": machine, "precision": "fp32", "train_options": ["--inside-share 0.7"]}) == \
        "AMD EPYC, fp32; --inside-share 0.7"
    assert said({"run": "r", "successes": 1}) == "not recorded"  # evaluated before runs recorded their machine
    # Since runs record the vector instructions torch uses (two AMD EPYCs here: AVX2 only, then AVX-512):
    assert said({"machine": {**machine, "isa": "AVX512"}, "precision": "fp32", "train_options": []}) == \
        "AMD EPYC (AVX512), fp32; the defaults"


def test_own_only_evaluates_the_invocations_runs_alone(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    args = anygoal.parse_args(["--methods", "regional", "--variant", "v", "--seed", "2"])
    for variant in ("", "v"):
        run = anygoal.run_dir("3", "shaped", "regional", 2, args.goal_frame, args.goal_format, variant)
        run.mkdir(parents=True)
        (run / "checkpoint.pt").write_bytes(b"trained")
    route = anygoal.ROUTE_RUNS / "task3" / "shaped" / "regional-s1"
    route.mkdir(parents=True)
    (route / "checkpoint.pt").write_bytes(b"trained")
    assert len(anygoal.evaluated_runs("3", "shaped", args)) == 3
    own = anygoal.evaluated_runs("3", "shaped", anygoal.parse_args(
        ["--methods", "regional", "--variant", "v", "--seed", "2", "--own-only"]))
    assert [r.name for r in own] == ["regional-any-polar-v-s2"]
