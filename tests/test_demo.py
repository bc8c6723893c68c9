"""`make demo`'s record: README quotes experiments/results/demo.json, which records what demo.py runs.

No training: these read the committed record, README and demo.py's settings only.
"""

from __future__ import annotations

import dataclasses
import json
import re
from pathlib import Path

import pytest

from experiments import demo

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "experiments" / "results" / "demo.json"
README = ROOT / "README.md"


@pytest.fixture(scope="module")
def record() -> dict:
    return json.loads(RECORD.read_text())


def demo_paragraph() -> str:
    """README's paragraph that starts with `make demo`."""
    paragraphs = re.split(r"\n\s*\n", README.read_text())
    found = [p for p in paragraphs if p.startswith("`make demo`")]
    assert len(found) == 1, "README.md: expected one paragraph starting with `make demo`"
    return " ".join(found[0].split())


def row(record: dict, method: str) -> dict:
    return next(r for r in record["table"] if r["method"] == method)


def quotes(record: dict) -> list[str]:
    """What README's demo paragraph must say, each piece rendered from demo.json."""
    settings, machine = record["settings"], record["machine"]
    pieces = [f"Task {settings['task']}", f"{settings['profile']} profile",
              f"{settings['max_frames']:,} frames per method", f"{settings['trials']} trials",
              f"{record['minutes']:.1f} minutes", machine["cpu"], f"{machine['cores']} cores", record["precision"],
              "experiments/results/demo.json", f"same {row(record, 'regional')['workers']} worker processes"]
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
    allowed = set()
    for piece in quotes(record):
        allowed.update(re.findall(r"\d[\d,.]*\d|\d", piece))
    allowed.add(str(record["settings"]["resolution"]))
    stray = [n for n in re.findall(r"\d[\d,.]*\d|\d", demo_paragraph()) if n.rstrip(".,") not in allowed]
    assert not stray, f"README.md's `make demo` paragraph has numbers {stray} that experiments/results/demo.json lacks"


def test_record_holds_demo_py_settings(record):
    assert record["settings"] == dataclasses.asdict(demo.DemoSettings()), (
        f"{RECORD}: recorded with other settings than experiments/demo.py's defaults; run `make demo` again")


def test_both_methods_trained_the_frame_budget_with_the_same_workers(record):
    budget = record["settings"]["max_frames"]
    regional, a3c = row(record, "regional"), row(record, "a3c")
    assert regional["workers"] == a3c["workers"]
    for r in (regional, a3c):
        # The budget holds within a few updates (one update: 16 envs × 20 steps per worker).
        assert budget <= r["frames"] <= budget * 1.01, r


def test_knobs():
    assert demo.from_env({}) == demo.DemoSettings()
    settings = demo.from_env({"DEMO_FRAMES": "20000", "DEMO_TRIALS": "3"})
    assert (settings.max_frames, settings.trials) == (20000, 3)
    with pytest.raises(SystemExit, match="DEMO_FRAMES"):
        demo.from_env({"DEMO_BUDGET": "5m"})


def test_train_args_same_budget_rebalance_only_regional():
    settings = demo.DemoSettings()
    regional = demo.train_args(settings, "task", Path("r"))
    a3c = demo.train_args(settings, "none", Path("a"))
    for args in (regional, a3c):
        assert args[args.index("--max-frames") + 1] == str(settings.max_frames)
        assert args[args.index("--profile") + 1] == settings.profile
        assert "--time-budget" not in args
    assert ("--rebalance" in regional) == (settings.rebalance is not None)
    assert "--rebalance" not in a3c  # the baseline's one model: distnav refuses it
    assert ("--leave-region" in regional) == (settings.leave_region is not None)
    assert "--leave-region" not in a3c  # whole-route episodes leave no region
