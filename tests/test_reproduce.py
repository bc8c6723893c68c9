"""`make reproduce`: the run matrix, the profiles on the command line, and REPORT.md generated from evaluations."""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import yaml
from click.testing import CliRunner

from distnav.train.config import PROFILES
from distnav_cli.main import main
from experiments import reproduce
from experiments.report import episodes_to, write_report
from scenes import write_task
from test_evaluate_cli import TINY_TRAIN
from test_selector import distinct_rooms

import numpy as np


def run(*args):
    result = CliRunner().invoke(main, [str(a) for a in args])
    return result.exit_code, result.output


def test_the_matrix_has_every_method_profile_and_seed_with_the_same_workers():
    args = reproduce.parse_args(["--tasks", "1", "--budget", "2m"])
    specs = reproduce.matrix(args, "1")
    assert len(specs) == 2 * 3 * 2  # profiles × methods × seeds
    assert len({s.path for s in specs}) == len(specs)
    assert {s.base_seed for s in specs} == {1, 1001}
    for spec in specs:
        argv = spec.train_args("2m", 64)
        assert argv[argv.index("--profile") + 1] == spec.profile and "--time-budget" in argv
        assert ("--no-aux" in argv) == spec.method.endswith("noaux")
        assert argv[argv.index("--regions") + 1] == ("none" if spec.method == "a3c" else "task")
        assert "--workers-per-region" not in argv  # the baseline runs as many workers as there are regions
    assert len(reproduce.matrix(args, "2")) == 2 * 3  # one seed on Task 2 by default


def test_episodes_to_reach_a_rolling_success_rate():
    success = np.array([0] * 60 + [1] * 100)
    assert episodes_to(success, 0.5, window=50) == 60 + 25
    assert episodes_to(success, 0.8, window=50) == 60 + 40
    assert episodes_to(np.zeros(80), 0.5, window=50) is None
    assert episodes_to(np.ones(10), 0.5, window=50) is None  # fewer episodes than the window


def test_the_shaped_profile_sets_its_fields_and_options_override_it(tmp_path):
    task = write_task(tmp_path / "task", distinct_rooms(), name="distinct")
    code, out = run("train", "--task", task, "--profile", "shaped", "--reward-shaping", 0.05,
                    "--out", tmp_path / "run", *TINY_TRAIN)
    assert code == 0, out
    config = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())
    assert config["train"]["profile"] == "shaped" and config["method"] == "regional-shaped"
    assert config["train"]["reward_shaping"] == 0.05 and config["train"]["leave_region"] == "fail"
    assert config["train"]["lr"] == 3e-4 and config["train"]["model"]["head_last_action"] is True
    # make reproduce retrains a run whose profile has changed since: here the shaping given on the command line.
    assert reproduce.profile_changes(tmp_path / "run", "shaped") == ["reward_shaping 0.05 → 0.1"]
    changes = reproduce.profile_changes(tmp_path / "run", "paper")
    assert {"leave_region fail → truncate", "reward_shaping 0.05 → 0.0"} <= set(changes)
    assert len(changes) == len(PROFILES["shaped"])  # every field the shaped profile sets differs from the paper's
    code, out = run("train", "--task", task, "--profile", "shaped", "--no-head-last-action", "--lr", 1e-3,
                    "--out", tmp_path / "run2", *TINY_TRAIN)
    assert code == 0, out
    config = yaml.safe_load((tmp_path / "run2" / "config.yaml").read_text())
    assert config["train"]["model"]["head_last_action"] is False and config["train"]["lr"] == 1e-3
    code, out = run("train", "--task", task, "--profile", "papr", "--out", tmp_path / "bad")
    assert code == 2 and "papr" in out


def test_report_is_generated_from_the_evaluation_json(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    task = write_task(tmp_path / "task", distinct_rooms(), name="distinct")
    root = Path("runs/reproduce/task1/paper")
    for method, regions in (("regional-s1", "task"), ("regional-noaux-s1", "task"), ("a3c-s1", "none")):
        extra = ["--no-aux"] if "noaux" in method else []
        code, out = run("train", "--task", task, "--regions", regions, "--out", root / method, *TINY_TRAIN, *extra,
                        "--max-frames", 400, "--max-episode-steps", 15)  # a few finished episodes for the curves
        assert code == 0, out
        if regions == "task":
            assert run("build-db", "--run", root / method, "--selector", "embedding")[0] == 0
    results = Path("results")
    results.mkdir()
    code, out = run("evaluate", "--task", task, "--trials", 4, "--max-steps", 30, "--json", results / "task1.json",
                    *sum((["--run", root / m] for m in ("regional-s1", "regional-noaux-s1", "a3c-s1")), []))
    assert code == 0, out
    code, out = run("evaluate", "--task", task, "--trials", 3, "--max-steps", 30, "--starts", "random",
                    "--json", results / "task1-random.json", "--run", root / "regional-s1", "--run", root / "a3c-s1")
    assert code == 0, out
    (results / "notes.md").write_text("Hand-written reading of the numbers.")
    report = write_report(SimpleNamespace(results=results, runs=Path("runs/reproduce")))
    text = report.read_text()
    data = json.loads((results / "task1.json").read_text())
    for entry in data["runs"].values():  # every run's evaluated success appears as printed
        assert f"| paper | {Path(entry['run']).name} | {entry['successes']}/{entry['trials']} |" in text
    assert "shortest-path oracle" in text and "uniform random" in text
    random_table = text[text.index("### Table II from random starts"):]
    for entry in json.loads((results / "task1-random.json").read_text())["runs"].values():
        assert f"| paper | {Path(entry['run']).name} | {entry['successes']}/3 |" in random_table
    assert "Machine:" in text and "commit" in text and "python -m experiments.reproduce --tasks 1" in text
    assert "frames/s" in text and "Hand-written reading" in text
    assert "the majority of its selector's last 5 answers" in text  # evaluate's default --smooth-k
    assert "The auxiliary task: episodes to 50 % / 80 %" in text
    figure = results / "task1_paper_aux.png"
    assert figure.is_file() and figure.name in text
    shutil.rmtree("runs")
