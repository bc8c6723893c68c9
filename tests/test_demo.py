"""`make demo`'s records: README quotes experiments/results/demo.json and demo_anygoal.json, which record
what demo.py and demo_anygoal.py run.

No training: these read the committed record, README and demo.py's settings only.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest

from experiments import demo_anygoal, demo_route as demo

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "experiments" / "results" / "demo.json"
ANYGOAL_RECORD = ROOT / "experiments" / "results" / "demo_anygoal.json"
README = ROOT / "README.md"
NUMBER = r"\d[\d,.]*\d|\d"


@pytest.fixture(scope="module")
def record() -> dict:
    return json.loads(RECORD.read_text())


@pytest.fixture(scope="module")
def anygoal_record() -> dict:
    return json.loads(ANYGOAL_RECORD.read_text())


def demo_paragraph(start: str = "`make demo`") -> str:
    """README's paragraph that starts with ``start``."""
    paragraphs = re.split(r"\n\s*\n", README.read_text())
    found = [p for p in paragraphs if p.startswith(start)]
    assert len(found) == 1, f"README.md: expected one paragraph starting with {start}"
    return " ".join(found[0].split())


def stray_numbers(paragraph: str, pieces: list[str], *extra: str) -> list[str]:
    """The numbers of ``paragraph`` that none of ``pieces`` (nor ``extra``) holds."""
    allowed = {n for piece in pieces for n in re.findall(NUMBER, piece)} | set(extra)
    return [n for n in re.findall(NUMBER, paragraph) if n.rstrip(".,") not in allowed]


def row(record: dict, method: str) -> dict:
    return next(r for r in record["table"] if r["method"] == method)


def quotes(record: dict) -> list[str]:
    """What README's demo paragraph must say, each piece rendered from demo.json."""
    settings, machine = record["settings"], record["machine"]
    regional, a3c = row(record, "regional"), row(record, "a3c")
    pieces = [f"Task {settings['task']}", f"{settings['profile']} profile", f"cap of {settings['max_frames']:,} frames",
              f"stopped at {regional['frames']:,} frames", f"A3C baseline on {a3c['frames']:,} frames",
              f"`--stop-handoffs {settings['stop_handoffs']}`", f"{settings['stop_window']} validations in a row",
              f"every {settings['validate_every']:,} frames", f"{settings['trials']} trials",
              f"{record['minutes']:.1f} minutes", machine["cpu"], f"{machine['cores']} cores", record["precision"],
              "experiments/results/demo.json", f"same {regional['workers']} worker processes",
              f"`--algo {settings['algo']}`"]
    if settings["algo"] == "ppo":
        pieces.append(f"`--ppo-epochs {settings['ppo_epochs']} --ppo-minibatches {settings['ppo_minibatches']} "
                      f"--ppo-advantages {settings['ppo_advantages']}`")
    pieces.append(f"{settings['resolution']}² images")
    pieces.append(f"`--decoder-resolution {settings['decoder_resolution']}`")
    for method in ("regional", "a3c"):
        pieces.append(f"{row(record, method)['train_s'] / 60:.1f} min of training")
    if settings["rebalance"] is not None:
        pieces.append(f"`--rebalance {settings['rebalance']}`")
    if settings.get("leave_region") is not None:
        pieces.append(f"`--leave-region {settings['leave_region']}`")
    for method, label in (("regional", "regional"), ("a3c", "A3C")):
        r = row(record, method)
        pieces.append(f"{label} {r['successes']}/{r['trials']}, SPL {r['spl']:.2f}")
    return pieces


def test_readme_quotes_the_demo_record(record):
    paragraph = demo_paragraph()
    missing = [piece for piece in quotes(record) if piece not in paragraph]
    assert not missing, (f"README.md's `make demo` paragraph does not say {missing} (from {RECORD.name}); "
                         "quote the record of the last `make demo` run")


def test_readme_demo_numbers_all_come_from_the_record(record):
    # Every number in the paragraph is one of the record's: a stale number left behind fails.
    stray = stray_numbers(demo_paragraph(), quotes(record))
    assert not stray, f"README.md's `make demo` paragraph has numbers {stray} that experiments/results/demo.json lacks"


def test_record_holds_demo_py_settings(record):
    assert record["settings"] == dataclasses.asdict(demo.DemoSettings()), (
        f"{RECORD}: recorded with other settings than experiments/demo_route.py's defaults; run `make demo` again")


def test_both_methods_trained_the_same_frames_with_the_same_workers(record):
    cap = record["settings"]["max_frames"]
    regional, a3c = row(record, "regional"), row(record, "a3c")
    assert regional["workers"] == a3c["workers"]
    # The regional run stops at its cap or earlier (its handoffs learnt); the baseline trains what it took, within
    # a few updates (one update: 16 envs × 20 steps per worker).
    assert regional["frames"] <= cap * 1.01, regional
    assert regional["frames"] <= a3c["frames"] <= regional["frames"] * 1.01, (regional, a3c)
    for r in (regional, a3c):
        assert 0 < r["kept_frames"] <= r["frames"], r  # the checkpoint evaluated: the best-validated one


def test_knobs():
    assert demo.from_env({}) == demo.DemoSettings()
    settings = demo.from_env({"DEMO_FRAMES": "20000", "DEMO_TRIALS": "3"})
    assert (settings.max_frames, settings.trials) == (20000, 3)
    with pytest.raises(SystemExit, match="DEMO_FRAMES"):
        demo.from_env({"DEMO_BUDGET": "5m"})


def test_train_args_the_baseline_trains_the_regional_runs_frames_and_only_regional_stops_early():
    settings = demo.DemoSettings()
    regional = demo.train_args(settings, "task", Path("r"))
    a3c = demo.train_args(settings, "none", Path("a"), frames=654_321)
    assert regional[regional.index("--max-frames") + 1] == str(settings.max_frames)
    assert a3c[a3c.index("--max-frames") + 1] == "654321"
    for args in (regional, a3c):
        assert args[args.index("--profile") + 1] == settings.profile
        assert args[args.index("--seed") + 1] == str(settings.seed)
        assert args[args.index("--validate-every") + 1] == str(settings.validate_every)
        assert "--time-budget" not in args
    assert regional[regional.index("--stop-handoffs") + 1] == str(settings.stop_handoffs)
    assert "--stop-handoffs" not in a3c  # equal frames: the baseline trains all of them
    assert ("--rebalance" in regional) == (settings.rebalance is not None)
    assert "--rebalance" not in a3c  # the baseline's one model: distnav refuses it
    assert ("--leave-region" in regional) == (settings.leave_region is not None)
    assert "--leave-region" not in a3c  # whole-route episodes leave no region


def test_the_demo_prints_one_line_a_step_with_the_time_so_far_and_an_estimate_of_the_time_left(monkeypatch, capsys):
    now = [0.0]
    durations = iter([10.0, 100.0, 50.0])

    def fake_timed(*args):
        seconds = next(durations)
        now[0] += seconds
        return seconds

    monkeypatch.setattr(demo, "timed", fake_timed)
    progress = demo.DemoProgress([("build", None), ("train a", 150_000), ("train b", 100_000)], clock=lambda: now[0])
    progress.run("scene")
    progress.run("train", "--max-frames", "150000")  # 1,500 frames/s, measured
    progress.run("train", frames=75_000)  # known better now than at the start: the first run's frames
    lines = [line for line in capsys.readouterr().out.splitlines() if line.startswith("=== demo")]
    # Before a training is measured: 30 s a step, 3,000 frames/s; then the measured rate.
    assert lines == ["=== demo step 1/3 · 0s in · ~1m53s left: build",
                     "=== demo step 2/3 · 10s in · ~1m23s left: train a",
                     "=== demo step 3/3 · 1m50s in · ~50s left: train b"]


# ------------------------------------------------------------------------- the any-goal part (Task 1)
ANYGOAL_START = "`make demo-anygoal`"


def anygoal_quotes(record: dict) -> list[str]:
    """What README's any-goal demo paragraph must say, each piece rendered from demo_anygoal.json."""
    settings, result, machine = record["settings"], record["result"], record["machine"]
    pieces = [f"Task {settings['task']}", f"{settings['max_frames']:,} frames", f"{settings['episodes']} episodes",
              f"seed {settings['episode_seed']}", f"{result['successes']}/{result['trials']}",
              f"SPL {result['spl']:.2f}", f"{record['minutes']:.1f} minutes", machine["cpu"],
              f"{machine['cores']} cores", record["precision"], "experiments/results/demo_anygoal.json",
              f"--from {settings['walk_from']} --to {settings['walk_to']}", f"SPL (m) {result['spl_metres']:.2f}",
              f"{settings['resolution']}² images"]
    for doors, group in result["by_doors"].items():
        pieces.append(f"{doors} door{'' if doors == '1' else 's'}: {group['successes']}/{group['trials']}")
    return pieces


def test_readme_quotes_the_anygoal_demo_record(anygoal_record):
    paragraph = demo_paragraph(ANYGOAL_START)
    missing = [piece for piece in anygoal_quotes(anygoal_record) if piece not in paragraph]
    assert not missing, (f"README.md's {ANYGOAL_START} paragraph does not say {missing} (from "
                         f"{ANYGOAL_RECORD.name}); quote the record of the last `make demo-anygoal` run")
    stray = stray_numbers(paragraph, anygoal_quotes(anygoal_record), "10")  # "10 actions apart": the episodes' rule
    assert not stray, f"README.md's {ANYGOAL_START} paragraph has numbers {stray} that {ANYGOAL_RECORD.name} lacks"


def test_anygoal_record_holds_the_script_settings_and_its_budget(anygoal_record):
    assert anygoal_record["settings"] == dataclasses.asdict(demo_anygoal.AnyGoalDemoSettings()), (
        f"{ANYGOAL_RECORD}: recorded with other settings than experiments/demo_anygoal.py's; run `make demo-anygoal`")
    result = anygoal_record["result"]
    assert result["trials"] == anygoal_record["settings"]["episodes"]
    assert sum(g["trials"] for g in result["by_doors"].values()) == result["trials"]
    budget = anygoal_record["settings"]["max_frames"]
    assert budget <= result["frames"] <= budget * 1.01, result


def test_anygoal_knobs_and_train_args():
    assert demo_anygoal.from_env({}) == demo_anygoal.AnyGoalDemoSettings()
    settings = demo_anygoal.from_env({"DEMO_ANYGOAL_FRAMES": "20000", "DEMO_ANYGOAL_EPISODES": "7"})
    assert (settings.max_frames, settings.episodes) == (20000, 7)
    args = demo_anygoal.train_args(settings, Path("r"))
    assert args[args.index("--goals") + 1] == "any"
    assert args[args.index("--algo") + 1] == "a3c"  # as its three fresh runs were measured
    assert args[args.index("--max-frames") + 1] == "20000"
    assert "--time-budget" not in args
