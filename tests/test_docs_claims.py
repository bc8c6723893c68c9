"""The measured results the user pages of the docs quote (docs/*.md; not the design notes, a dated history) are the
committed result files' (issue #44): each claim is a page, the phrase as the page prints it with a `{}` (and the
format spec) where each number stands, the result files under experiments/results/ and the function that reads the
numbers from them. The phrase filled with the file's values must be in the page, so an edit of either side fails.

A comparison the page states without a number ("crossed more than ...") is a fact: the phrase as printed and a
function that says whether the files bear it out. The robot page's latency table is held to its file by
tests/test_readme_runtime.py, the README's results table by tests/test_docs.py."""

from __future__ import annotations

import json
import re
import string
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
RESULTS = ROOT / "experiments" / "results"

ANY1, ANY2, ANY3 = (f"anygoal/task{n}-episodes.json" for n in (1, 2, 3))
COUNT_WORDS = {1: "one", 2: "two", 3: "three"}
TIMES_WORDS = {1: "once", 2: "twice"}


def load(name: str) -> Any:
    """A result file: a JSON file's data, a REPORT.md's text."""
    path = RESULTS / name
    return json.loads(path.read_text()) if path.suffix == ".json" else path.read_text()


def row(data: dict, name: str) -> dict:
    """The evaluation row whose run folder ends with `name` (e.g. "shaped/regional-any-robot-s1")."""
    rows = [r for key, r in data["runs"].items() if key.endswith("/" + name)]
    assert len(rows) == 1, f"{len(rows)} rows end with /{name}"
    return rows[0]


def one(values: list) -> Any:
    """The value all of them have (a sentence that names one number for several rows)."""
    assert len(set(values)) == 1, f"the rows differ: {values}"
    return values[0]


def one_or_more(rows: list[dict]) -> list[dict]:
    assert rows, "no such rows"
    return rows


def score(r: dict) -> str:
    return f"{r['successes']}/{r['trials']}"


def minutes(*rows: dict) -> int:
    """The time budget the rows trained to, in minutes (each row's budget.time_budget, "8m")."""
    budget = one([r["budget"]["time_budget"] for r in rows])
    found = re.fullmatch(r"(\d+)m", budget)
    assert found, budget
    return int(found.group(1))


def frames(*rows: dict) -> int:
    """The frame budget the rows trained to (budget.max_frames)."""
    return int(one([r["budget"]["max_frames"] for r in rows]))


def trials(*rows: dict) -> int:
    return int(one([r["trials"] for r in rows]))


def machine(report: str) -> tuple[str, int, bool]:
    """A generated REPORT.md's machine: the CPU, its cores, whether it has bf16 matrix engines."""
    found = re.search(r"(?:^|[;:] )([^;:\n]+), (\d+) cores, ([^;\n]*)", report, re.M)
    assert found, "the report names no machine"
    return found.group(1), int(found.group(2)), "bf16 matrix engines" in found.group(3)


def paper_rows(data: dict) -> list[dict]:
    """The rows of a make-reproduce evaluation trained under the paper profile (runs/reproduce/taskN/paper/...)."""
    return [r for r in data["runs"].values() if r["run"].split("/")[3] == "paper"]


def by_name(data: dict) -> dict[str, dict]:
    """The rows by profile and run ("shaped/regional-any-s1"), as a report names them."""
    names = {key.split("/", 3)[3]: r for key, r in data["runs"].items()}
    assert len(names) == len(data["runs"]), "two rows of one name"
    return names


def ppo_against_a3c(*files: dict) -> tuple[set[tuple[str, str, str]], set[tuple[str, str, str]]]:
    """Each any-goal file's fp32 PPO rows (distnav's: "-ppo" in the name, not Stable-Baselines3's "sb3-" peer) against
    its A3C rows at the same frame budget: the (task, PPO row, A3C row) pairs where the PPO row's SPL is not higher,
    and those where it crossed fewer (a bf16 run is the precision's row, training.md's, not the learner's)."""
    not_higher, fewer = set(), set()
    for data in files:
        frame_rows = {n: r for n, r in by_name(data).items() if (r.get("budget") or {}).get("max_frames")}
        ours = {n: r for n, r in frame_rows.items() if not n.rsplit("/", 1)[1].startswith("sb3-")}
        ppo = {n: r for n, r in ours.items() if "-ppo" in n and r.get("precision", "fp32") == "fp32"}
        a3c = {n: r for n, r in ours.items() if "ppo" not in n}
        pairs = [(p, a) for p in ppo for a in a3c if frames(ppo[p]) == frames(a3c[a])]
        assert pairs, f"{data['task']}: no PPO row beside an A3C row at its frames"
        for p, a in pairs:
            if not ppo[p]["spl"] > a3c[a]["spl"]:
                not_higher.add((data["task"], p, a))
            if ppo[p]["successes"] < a3c[a]["successes"]:
                fewer.add((data["task"], p, a))
    return not_higher, fewer


PPO_BEHIND_A3C: tuple[set, set] = (set(), {("task2", "shaped/regional-any-polar-ppo-sb3-1M-s1",
                                              "shaped/a3c-any-polar-noaux-1M-s1")})
"""What ppo_against_a3c finds: the rows behind the A3C row at their frames on SPL, and on success."""


@dataclass(frozen=True)
class Claim:
    page: str
    phrase: str
    sources: tuple[str, ...]
    values: Callable[..., tuple]

    def __str__(self) -> str:
        return f"{self.page}: {self.phrase[:60]}"


@dataclass(frozen=True)
class Fact:
    page: str
    phrase: str
    sources: tuple[str, ...]
    holds: Callable[..., bool]

    def __str__(self) -> str:
        return f"{self.page}: {self.phrase[:60]}"


CLAIMS = [
    Claim(
        "navigation.md",
        "on Task 1 with {} minutes of training, the robot's frame crossed {} of the {} episodes, the global frame {}",
        (ANY1,),
        lambda d: (
            minutes(row(d, "regional-any-robot-s1"), row(d, "regional-any-s1")),
            row(d, "regional-any-robot-s1")["successes"],
            trials(row(d, "regional-any-robot-s1"), row(d, "regional-any-s1")),
            row(d, "regional-any-s1")["successes"],
        ),
    ),
    Claim(
        "navigation.md",
        "{} of the {} episodes against the cartesian form's {}, SPL {:.2f} against {:.2f}, and "
        "{:.2f} wall hits per successful episode against {:.2f}",
        (ANY1,),
        lambda d: (
            row(d, "regional-any-polar-s1")["successes"],
            trials(row(d, "regional-any-polar-s1"), row(d, "regional-any-robot-s1")),
            row(d, "regional-any-robot-s1")["successes"],
            row(d, "regional-any-polar-s1")["spl"],
            row(d, "regional-any-robot-s1")["spl"],
            row(d, "regional-any-polar-s1")["avg_collisions"],
            row(d, "regional-any-robot-s1")["avg_collisions"],
        ),
    ),
    Claim(
        "navigation.md",
        "On Task 3 its two seeds crossed {} and {} of the {} episodes (`task3-episodes.json`, the "
        "`-noaux-inside07` rows, against {} for the half-and-half run)",
        (ANY3,),
        lambda d: (
            row(d, "regional-any-polar-noaux-inside07-s1")["successes"],
            row(d, "regional-any-polar-noaux-inside07-s2")["successes"],
            trials(row(d, "regional-any-polar-noaux-inside07-s1"), row(d, "regional-any-polar-noaux-inside07-s2")),
            row(d, "shaped/regional-any-polar-noaux-s1")["successes"],
        ),
    ),
    Claim(
        "navigation.md",
        "the two runs with no option crossed {} and {} of the {} episodes with SPL {:.2f} and {:.2f}, the two with "
        "`--inside-share 0.7` {} and {} with SPL {:.2f} and {:.2f}",
        (ANY3,),
        lambda d: (
            *(row(d, f"regional-any-polar-ppo-2p5M-s{seed}")["successes"] for seed in (1, 2)),
            trials(*(row(d, f"regional-any-polar-ppo-2p5M-s{seed}") for seed in (1, 2))),
            *(row(d, f"regional-any-polar-ppo-2p5M-s{seed}")["spl"] for seed in (1, 2)),
            *(row(d, f"regional-any-polar-ppo-sb3-inside07-2p5M-s{seed}")["successes"] for seed in (1, 2)),
            *(row(d, f"regional-any-polar-ppo-sb3-inside07-2p5M-s{seed}")["spl"] for seed in (1, 2)),
        ),
    ),
    Claim(
        "training.md",
        "a Task 3 run trained in bf16 crossed {} of the {} episodes with SPL {:.2f}, where the two fp32 runs crossed "
        "{} and {}",
        (ANY3,),
        lambda d: (
            row(d, "regional-any-polar-ppo-bf16-2p5M-s1")["successes"],
            row(d, "regional-any-polar-ppo-bf16-2p5M-s1")["trials"],
            row(d, "regional-any-polar-ppo-bf16-2p5M-s1")["spl"],
            *(row(d, f"regional-any-polar-ppo-2p5M-s{seed}")["successes"] for seed in (1, 2)),
        ),
    ),
    Claim(
        "training.md",
        "evaluated in fp32 it crossed the same {}",
        ("precision/task3-anygoal-bf16-run-evaluated-fp32.json", ANY3),
        lambda fp32, bf16: (  # "the same": the bf16 evaluation's count too
            one([*(r["successes"] for r in fp32["runs"].values()),
                 row(bf16, "regional-any-polar-ppo-bf16-2p5M-s1")["successes"]]),
        ),
    ),
    Claim(
        "navigation.md",
        "on Task 2 (three rooms, {} minutes) the larger share",
        (ANY2,),
        lambda d: (
            minutes(
                row(d, "regional-any-polar-noaux-inside07-s1"),
                row(d, "regional-any-polar-noaux-s1"),
                row(d, "regional-any-polar-noaux-s2"),
            ),
        ),
    ),
    Claim(
        "navigation.md",
        "on Task 3 the first such run crossed {} of {} in {:,} frames, where A3C's regional run at "
        "those frames crossed {}",
        (ANY3,),
        lambda d: (
            row(d, "regional-any-polar-ppo-sb3-inside07-2p5M-s1")["successes"],
            row(d, "regional-any-polar-ppo-sb3-inside07-2p5M-s1")["trials"],
            frames(row(d, "regional-any-polar-ppo-sb3-inside07-2p5M-s1"), row(d, "regional-any-polar-ent0-2p5M-s1")),
            row(d, "regional-any-polar-ent0-2p5M-s1")["successes"],
        ),
    ),
    *(
        Claim(
            page,
            "(Task 2's `-ppo-sb3-1M-s1`: {} of {}, against {} for the one-model A3C run",
            (ANY2,),
            lambda d: (
                row(d, "regional-any-polar-ppo-sb3-1M-s1")["successes"],
                trials(row(d, "regional-any-polar-ppo-sb3-1M-s1"), row(d, "a3c-any-polar-noaux-1M-s1")),
                row(d, "a3c-any-polar-noaux-1M-s1")["successes"],
            ),
        )
        for page in ("navigation.md", "training.md")
    ),
    Claim(
        "training.md",
        "there the paper profile crossed Tasks 1, 2 and 3 at most {} in {} trials and the real "
        "environment (two regions) in {}",
        ("task1.json", "task2.json", "task3.json", "taskreal.json"),
        lambda *tasks: (
            TIMES_WORDS.get(n := max(r["successes"] for d in tasks[:3] for r in paper_rows(d)), f"{n} times"),
            trials(*(r for d in tasks[:3] for r in paper_rows(d))),
            one([score(r) for r in paper_rows(tasks[3])]),
        ),
    ),
    Claim(
        "distributed.md",
        "one rank crossed in {} and {}, two ranks summing in {} and {}, two ranks averaging in {} "
        "and {} (its `task1.json`)",
        ("distributed/task1.json",),
        lambda d: tuple(
            score(row(d, f"shaped-{ranks}/regional-s{seed}"))
            for ranks in ("1rank", "2ranks-sum", "2ranks")
            for seed in (1, 2)
        ),
    ),
    Claim(
        "distributed.md",
        "generated on an {}, {} cores)",
        ("distributed/REPORT.md",),
        lambda report: machine(report)[:2],
    ),
    Claim(
        "experiments.md",
        "The 256² bf16 run crossed Task 1 in {} trials, SPL {:.2f} (`precision/task1.json`",
        ("precision/task1.json",),
        lambda d: (score(row(d, "shaped-bf16-256/regional-s1")), row(d, "shaped-bf16-256/regional-s1")["spl"]),
    ),
    Claim(
        "experiments.md",
        "the report names its machine, an {} {} bf16 matrix engines, {} cores)",
        ("precision/REPORT.md",),
        lambda report: (machine(report)[0], "with" if machine(report)[2] else "without", machine(report)[1]),
    ),
    Claim(
        "tasks.md",
        "Task 3's lobby is cut in {} strips (`{}` and `{}` in regions.json",
        ("regions.json",),
        lambda d: (COUNT_WORDS[len(strips := [n for n, w in d["3"]["within"].items() if w["in"] == "lobby"])], *strips),
    ),
    Claim(
        "tasks.md",
        "(`{}`, the {} region regions.json lists as `straddling` two hand-drawn ones)",
        ("regions.json",),
        lambda d: (
            one(straddling := [n for task in d.values() for n in task["straddling"]]),
            COUNT_WORDS[len(straddling)],
        ),
    ),
    Claim(
        "training.md",
        "at {:,} frames both seeds with it crossed {} and {} of the {} episodes, SPL {:.3f} and {:.3f} in actions, "
        "against {} and {} (SPL {:.3f} and {:.3f}) for both seeds without it",
        (ANY3,),
        lambda d: (
            one([row(d, f"regional-any-polar-ppo{v}-2p5M-s{s}")["budget"]["trained_frames"]
                 for v in ("", "-mirror1") for s in (1, 2)]),
            *(row(d, f"regional-any-polar-ppo-mirror1-2p5M-s{s}")["successes"] for s in (1, 2)),
            trials(*(row(d, f"regional-any-polar-ppo{v}-2p5M-s{s}") for v in ("", "-mirror1") for s in (1, 2))),
            *(row(d, f"regional-any-polar-ppo-mirror1-2p5M-s{s}")["spl"] for s in (1, 2)),
            *(row(d, f"regional-any-polar-ppo-2p5M-s{s}")["successes"] for s in (1, 2)),
            *(row(d, f"regional-any-polar-ppo-2p5M-s{s}")["spl"] for s in (1, 2)),
        ),
    ),
    Claim(
        "training.md",
        "On Task 3 at {:,}\nframes the two seeds trained with it crossed {} and {} of the {} episodes, with SPL {:.3f} "
        "and {:.3f} in actions\nand {:.3f} and {:.3f} in metres, against {} and {} (SPL {:.3f} and {:.3f}) for the two "
        "seeds without it",
        (ANY3,),
        lambda d: (
            one([row(d, f"regional-any-polar-ppo-{v}-2p5M-s{s}")["budget"]["trained_frames"]
                 for v in ("turn", "mirror1") for s in (1, 2)]),
            *(row(d, f"regional-any-polar-ppo-turn-2p5M-s{s}")["successes"] for s in (1, 2)),
            trials(*(row(d, f"regional-any-polar-ppo-{v}-2p5M-s{s}") for v in ("turn", "mirror1") for s in (1, 2))),
            *(row(d, f"regional-any-polar-ppo-turn-2p5M-s{s}")["spl"] for s in (1, 2)),
            *(row(d, f"regional-any-polar-ppo-turn-2p5M-s{s}")["spl_metres"] for s in (1, 2)),
            *(row(d, f"regional-any-polar-ppo-mirror1-2p5M-s{s}")["successes"] for s in (1, 2)),
            *(row(d, f"regional-any-polar-ppo-mirror1-2p5M-s{s}")["spl"] for s in (1, 2)),
        ),
    ),
    Claim(
        "training.md",
        "the two runs without it then crossed {} and {}, SPL {:.3f} and {:.3f}",
        ("anygoal/task3-episodes-turn.json",),
        lambda d: (
            *(row(d, f"regional-any-polar-ppo-mirror1-2p5M-s{s}")["successes"] for s in (1, 2)),
            *(row(d, f"regional-any-polar-ppo-mirror1-2p5M-s{s}")["spl"] for s in (1, 2)),
        ),
    ),
    Claim(
        "training.md",
        "at 0.7\nthe run trained with the mask crossed {} with SPL {:.3f}",
        ("anygoal/task3-episodes-t0.7.json",),
        lambda d: (row(d, "regional-any-polar-ppo-turn-2p5M-s1")["successes"],
                   row(d, "regional-any-polar-ppo-turn-2p5M-s1")["spl"]),
    ),
]

FACTS = [
    Fact(
        "navigation.md",
        "On Task 3 both seeds trained so crossed more of the 500 episodes, with a higher SPL in actions and in "
        "metres, than both seeds without it at the same frames",
        (ANY3,),
        lambda d: all(
            row(d, f"regional-any-polar-ppo-turn-2p5M-s{t}")[key] > row(d, f"regional-any-polar-ppo-mirror1-2p5M-s{s}")[key]
            and row(d, f"regional-any-polar-ppo-turn-2p5M-s{t}")["budget"]["trained_frames"]
            == row(d, f"regional-any-polar-ppo-mirror1-2p5M-s{s}")["budget"]["trained_frames"]
            for key in ("successes", "spl", "spl_metres") for s in (1, 2) for t in (1, 2)),
    ),
    Fact(
        "training.md",
        "Without it, most of a Task 3 success's hits were hits right after a hit",
        ("dithering/task3-64-afterhit.json",),
        lambda d: all(r["per_success"]["repeat_hits"] > r["avg_collisions"] / 2 for r in d["rows"]
                      if r["run"].endswith("-ppo-mirror1-2p5M-s1")) and any(
            r["run"].endswith("-ppo-mirror1-2p5M-s1") for r in d["rows"]),
    ),
    Fact(
        "navigation.md",
        "both Task 2 seeds and the Task 3 run without it crossed more of the fixed episodes than "
        "the run with it at the same budget, and so did both Task 3 seeds with the larger share",
        (ANY2, ANY3),
        lambda t2, t3: all(
            row(d, without)["successes"] > row(d, "shaped/regional-any-polar-s1")["successes"]
            and minutes(row(d, without), row(d, "shaped/regional-any-polar-s1")) > 0
            for d, without in (
                (t2, "regional-any-polar-noaux-s1"),
                (t2, "regional-any-polar-noaux-s2"),
                (t3, "shaped/regional-any-polar-noaux-s1"),
                (t3, "regional-any-polar-noaux-inside07-s1"),
                (t3, "regional-any-polar-noaux-inside07-s2"),
            )
        ),
    ),
    Fact(
        "navigation.md",
        "the larger share crossed fewer than half and half (`task2-episodes.json`)",
        (ANY2,),
        lambda d: all(
            row(d, "regional-any-polar-noaux-inside07-s1")["successes"] < row(d, half)["successes"]
            for half in ("regional-any-polar-noaux-s1", "regional-any-polar-noaux-s2")
        ),
    ),
    Fact(
        "navigation.md",
        "every fp32 run of the any-goal study had a higher SPL than the A3C runs of its task at equal "
        "frames, and crossed as many of its episodes or more but one (Task 2's `-ppo-sb3-1M-s1`",
        (ANY1, ANY2, ANY3),
        lambda *files: ppo_against_a3c(*files) == PPO_BEHIND_A3C,
    ),
    Fact(
        "training.md",
        "every such run in fp32 had a higher SPL than the A3C runs of its task at the same frames, and "
        "crossed as many of its task's fixed episodes or more but one (Task 2's `-ppo-sb3-1M-s1`",
        (ANY1, ANY2, ANY3),
        lambda *files: ppo_against_a3c(*files) == PPO_BEHIND_A3C,
    ),
    Fact(
        "tasks.md",
        "its corridor_north and corridor_east come out as one L-shaped corridor",
        ("regions.json",),
        lambda d: d["3"]["per_hand"]["corridor_north"]["best"] == d["3"]["per_hand"]["corridor_east"]["best"],
    ),
]


def flat(text: str) -> str:
    """The text with each run of white space one space: a phrase reads the same wherever the page wraps it."""
    return " ".join(text.split())


def page_text(page: str) -> str:
    return flat((DOCS / page).read_text())


def pattern(phrase: str) -> str:
    """A regular expression matching the phrase whatever its numbers read."""
    parts = list(string.Formatter().parse(flat(phrase)))
    return "".join(  # a number the phrase ends on reads up to the next space
        re.escape(literal) + ("" if field is None else r"(\S+)" if i == len(parts) - 1 else "(.+?)")
        for i, (literal, field, _, _) in enumerate(parts)
    )


@pytest.mark.parametrize("claim", CLAIMS, ids=str)
def test_the_page_quotes_the_result_file(claim: Claim):
    text = page_text(claim.page)
    printed = re.search(pattern(claim.phrase), text)
    assert printed, f"docs/{claim.page} no longer says {claim.phrase!r}: update or remove its claim here"
    expected = flat(claim.phrase.format(*claim.values(*map(load, claim.sources))))
    assert expected in text, (
        f"docs/{claim.page} prints {printed.group(0)!r}; {', '.join(claim.sources)} gives {expected!r}"
    )


@pytest.mark.parametrize("fact", FACTS, ids=str)
def test_the_result_files_bear_out_the_page(fact: Fact):
    assert flat(fact.phrase) in page_text(fact.page), (
        f"docs/{fact.page} no longer says {fact.phrase!r}: update or remove its fact here"
    )
    assert fact.holds(*map(load, fact.sources)), f"{', '.join(fact.sources)} no longer bear out docs/{fact.page}"


def test_the_pattern_finds_a_phrase_whatever_its_numbers():
    assert re.fullmatch(pattern("crossed {} of {:,} frames"), "crossed 12 of 2,500,000 frames")
    assert not re.search(pattern("crossed {} of {:,} frames"), "crossed 12 in 2,500,000 frames")
    assert re.search(pattern("in {}"), "in 100/100 (its file)").group(1) == "100/100"
