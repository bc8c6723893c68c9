"""The report's claims: pure functions of the loaded evaluation rows and run facts (:mod:`.load`) — which
method beats which, what a run's budget was, where a run reached 80 %, which head is weakest. They read no
file and format no table (:mod:`.render` does), so each is tested alone (tests/test_report.py)."""

from __future__ import annotations

import numpy as np

from distnav.train_config import PROFILES
from experiments.common import profile_settings
from experiments.matrix import METHODS, PROFILE_ORDER
from experiments.report.load import THRESHOLDS, WINDOW_BEFORE_RECORDED

PAPER_EPISODES = 1200
"""The x-axis of the paper's Fig. 11–12 (episodes): ours is cut there unless every run converged sooner."""
PAPER_TABLE_III = {"successes": 76, "trials": 100, "avg_collisions": 299.03, "avg_length": 567.53}
"""The paper's Table III ('Ours', real environment, Sec. V-C), quoted beside ours."""
MARGIN = 10
"""Points of whole-route success by which one method must lead, with the seeds' ranges apart, to 'beat' another."""
__all__ = ["MARGIN", "PAPER_EPISODES", "PAPER_TABLE_III", "THRESHOLDS"]


# -------------------------------------------------------------------------------------------- order and groups
def profile_key(profile: str) -> tuple:
    """Sort key of a run's profile column: the matrix's profiles in make reproduce's order, each before its variants."""
    base, _, variant = profile.partition("-")
    return (PROFILE_ORDER.index(base) if base in PROFILE_ORDER else len(PROFILE_ORDER), base, variant)


def method_order(method: str) -> int:
    """Position of a method in distnav's METHODS (unknown ones last)."""
    return METHODS.index(method) if method in METHODS else len(METHODS)


def method_groups(runs: dict, parts: dict) -> dict[tuple[str, str], list[dict]]:
    """{(profile, method): the evaluation entries of its seeds}, profiles in :func:`profile_key` order."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for name in sorted(runs, key=lambda n: (profile_key(parts[n][0]), parts[n][2])):
        groups.setdefault(parts[name][:2], []).append(runs[name])
    return groups


def seed_groups(runs: dict, parts: dict) -> dict[tuple[str, str], list[dict]]:
    """{(profile, method): entries} in the JSON's order (Table II's mean over seeds)."""
    groups: dict[tuple[str, str], list[dict]] = {}
    for name, e in runs.items():
        groups.setdefault(parts[name][:2], []).append(e)
    return groups


# -------------------------------------------------------------------------------------------- who beats whom
def beats(regional: list[float], baseline: list[float]) -> bool:
    """Whether the regional method's success rates (fractions, one per seed) beat the baseline's: ahead by
    at least MARGIN points on the mean, with every seed above every baseline seed."""
    diff = 100 * (float(np.mean(regional)) - float(np.mean(baseline)))
    return diff >= MARGIN and min(regional) > max(baseline)


def verdict(regional: list[float], baseline: list[float], other: str = "A3C") -> str:
    """How the regional method's success rates (fractions, one per seed) compare with ``other``'s."""
    diff = 100 * (float(np.mean(regional)) - float(np.mean(baseline)))
    if beats(regional, baseline):
        return f"beats {other} by {diff:.0f} points"
    if diff <= -MARGIN and max(regional) < min(baseline):
        return f"falls behind {other} by {-diff:.0f} points"
    if abs(diff) < MARGIN:
        return f"matches {other}" + (f" ({diff:+.0f} points)" if round(diff) else "")
    return f"is {abs(diff):.0f} points {'ahead of' if diff > 0 else 'behind'} {other}, but the seeds overlap"


def trained_on(facts: dict, unrecorded: str = "–") -> str:
    """The CPUs a run trained on (config.yaml's ``machines``, in order); ``unrecorded`` where it has none."""
    return " → ".join(m["cpu"] for m in facts.get("machines") or []) or unrecorded


def compute_gap(regional: list[dict], a3c: list[dict], facts: dict[str, dict]) -> dict | None:
    """Whether a comparison's runs trained on different machines, in different precisions, or got frames more
    than 10 % apart in the same budget: → {"where": [regional's, A3C's], "frames": [their means]}; None where
    they did not, or without every side's facts (``facts`` by run folder)."""
    got = [[facts[e["run"]] for e in entries if e["run"] in facts] for entries in (regional, a3c)]
    if not all(got):
        return None
    frames = [float(np.mean([f["frames"] for f in group])) for group in got]
    where = [sorted({f"{trained_on(f, 'an unrecorded machine')}, {f['precision']}" for f in group})
             for group in got]
    if where[0] == where[1] and abs(frames[1] / frames[0] - 1) <= 0.1:
        return None
    return {"where": where, "frames": frames}


# -------------------------------------------------------------------------------------------- training facts
def first_point(points: list[dict], threshold: float = THRESHOLDS[-1]) -> dict | None:
    """The first checkpoint (a curve point) whose whole-route success reaches ``threshold``."""
    return next((point for point in points if point["success_rate"] >= threshold), None)


def first_minute(points: list[dict], threshold: float = THRESHOLDS[-1]) -> float | None:
    """Minutes of training of the first checkpoint whose whole-route success reaches ``threshold``."""
    point = first_point(points, threshold)
    return None if point is None else point["elapsed_s"] / 60


def window_of(facts: dict) -> int:
    """The rolling window (episodes) of a run's milestones and final success."""
    return int(facts.get("window", WINDOW_BEFORE_RECORDED))


def windows(facts: list[dict]) -> list[int]:
    """The rolling windows the given runs' facts used, each once, in order."""
    return sorted({window_of(f) for f in facts})


def weakest_head(facts: dict | None) -> tuple[str, float] | None:
    """The region head with the lowest rolling success at the end of training, and that rate (None: unknown)."""
    final = (facts or {}).get("final_success") or {}
    if not final:
        return None
    weakest = min(final, key=lambda name: final[name])
    return weakest, final[weakest]


def mean_reached(values: list[float | None]) -> tuple[float | None, int, int]:
    """(the mean of the values that are not None, how many those are, how many in all) — e.g. the minutes to
    80 % of the seeds that got there."""
    reached = [v for v in values if v is not None]
    return (float(np.mean(reached)) if reached else None), len(reached), len(values)


def minutes_to_last(facts: dict, region: str) -> float | None:
    """Minutes of training until ``region`` reached the last of THRESHOLDS' rolling success (None: not reached)."""
    return (facts.get("minutes_to") or {}).get(region, [None, None])[-1]


def frame_share(facts: dict, region: str) -> float | None:
    """The fraction of all the run's frames spent on ``region`` (None: not recorded)."""
    frames = facts.get("head_frames") or {}
    return frames[region] / max(sum(frames.values()), 1) if region in frames else None


def every_region_by(facts: dict) -> float | None:
    """The minute by which every region had reached the last of THRESHOLDS (None: some never did, or unknown)."""
    got = [v[-1] for v in (facts.get("minutes_to") or {}).values()]
    return None if not got or any(v is None for v in got) else max(got)


def aux_axis(facts: list[dict]) -> tuple[int, bool]:
    """Fig. 11–12's x-axis cut (episodes), and whether every region of these runs reached the last of
    THRESHOLDS: 1.25 × the last episode one did (at least 100), else the paper's :data:`PAPER_EPISODES`."""
    reached = [pair[-1] for f in facts for pair in f["to"].values()]
    converged = bool(reached) and all(e is not None for e in reached)
    return (max(100, int(1.25 * max(reached))) if converged else PAPER_EPISODES), converged


def rebalance_pairs(parts: dict, facts: dict, suffix: str) -> list[tuple[str, str]]:
    """(variant run, its fixed-split twin) for every regional run of a '<P><suffix>' profile whose twin (profile
    '<P>', same seed) has facts too."""
    pairs = []
    for name, (profile, method, seed) in parts.items():
        if not profile.endswith(suffix) or method != "regional" or name not in facts:
            continue
        base = next((n for n, p in parts.items() if p == (profile[: -len(suffix)], method, seed) and n in facts), None)
        if base is not None:
            pairs.append((name, base))
    return pairs


def option_value(options: list[str], name: str) -> str | None:
    """The value given to ``--name`` in `distnav train` options (None: not given)."""
    flag = "--" + name.replace("_", "-")
    return options[options.index(flag) + 1] if flag in options[:-1] else None


# -------------------------------------------------------------------------------------------- budgets
def budget_key(record: dict | None) -> str | None:
    """A budget as one short text: the wall clock ('8m'), the frames ('800,000 frames'), the episodes per region,
    or those of them that were set ('8m or 800,000 frames'); None: unrecorded."""
    if not record:
        return None
    said = [str(record["time_budget"])] if record.get("time_budget") else []
    if record.get("max_frames"):
        said.append(f"{int(record['max_frames']):,} frames")
    if record.get("episodes"):
        said.append(f"{int(record['episodes']):,} episodes a region")
    return " or ".join(said) or None


# -------------------------------------------------------------------------------------------- the profiles
def profile_changes() -> dict[str, dict]:
    """Per profile (PROFILES' order), the settings it gives that the default profile does not: the first profile
    (distnav train's default) with every key any profile sets, the others against it."""
    default, *others = PROFILES
    base = profile_settings(default)
    return {default: base, **{p: {k: v for k, v in profile_settings(p).items() if base[k] != v} for p in others}}


def entry_starts() -> dict[str, float]:
    """Per profile, the fraction of episodes that start where the route enters the region (A3C: the task's start)."""
    return {p: profile_settings(p)["entry_starts"] for p in PROFILES}
