"""Evaluation metrics (paper section V-B, Table II) as pure functions of the trials of one policy.

A :class:`TrialResult` records one trial (:mod:`distnav.nav.trials` runs them). Over the trials of
one policy (:func:`summarize`, keys :data:`JSON_KEYS`):

* success — successes / trials;
* average hitting times and average length — mean collisions and mean actions over the
  *successful* trials only, as the paper defines them (None when no trial succeeded); average turns, the
  same for the turns on the spot (left or right): with the hits, where a success's actions beyond the shortest
  path went;
* SPL (Anderson et al. 2018) — mean over all trials of S_i · l_i / max(p_i, l_i), with l_i the
  shortest path length and p_i the actions taken, both in actions: every turn and every blocked move counts;
* SPL in metres — the same with l_i the geodesic distance in metres and p_i the metres walked, as
  habitat-lab measures it (a turn or a blocked move walks none): how far the walk strayed, not how often the
  robot turned or bumped;
* Soft-SPL in actions — mean of (1 − d_i / l_i)⁺ · l_i / max(p_i, l_i), d_i the final distance, all three
  counted in actions: credit for progress, success or not;
* Soft-SPL in metres — the same in metres (d_i the geodesic metres left, p_i the metres walked), as habitat-lab
  measures it;
* final distance — mean geodesic distance (actions) from the last pose to the goal;
* selector accuracy — over every step of every trial, how often the region whose head acted was
  the true region of the pose (None for a policy without a selector).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np

from distnav.world.grid import LEFT, RIGHT

TURNS = (LEFT, RIGHT)
"""The actions that turn on the spot."""
JSON_KEYS = ("success_rate", "successes", "trials", "avg_collisions", "avg_length", "avg_turns", "spl", "spl_metres",
             "soft_spl", "soft_spl_metres", "final_distance", "selector_accuracy")
"""The keys of :func:`summarize` (and of each row of ``distnav evaluate --json``)."""


@dataclass
class TrialResult:
    """One trial: outcome, counts, the poses it visited and what the policy chose at each (what a video shows)."""

    success: bool
    actions: int
    """Actions taken (p_i)."""
    collisions: int
    """Blocked forward moves ("hitting times")."""
    shortest: int
    """Fewest actions from the start to the goal (l_i)."""
    final_distance: int
    """Fewest actions from the last pose to the goal (0 on success)."""
    poses: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(actions + 1,) pose indices visited, the start first."""
    selected: np.ndarray | None = None
    """(actions,) world region index whose head chose each action; None without a selector."""
    true_regions: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(actions,) world region index of the pose each action was chosen at."""
    taken: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    """(actions,) the actions chosen, in order (indices into :data:`distnav.env.ACTION_NAMES`)."""
    shortest_metres: float = float("nan")
    """Geodesic distance from the start to the goal, metres (the l_i of SPL in metres; NaN: not measured)."""
    walked_metres: float = float("nan")
    """Metres walked (the p_i of SPL in metres)."""
    final_metres: float = float("nan")
    """Geodesic metres from the last pose to the goal (the d_i of Soft-SPL in metres; 0 on success)."""
    doors: np.ndarray | None = None
    """(actions,) the door of the region graph the plan led to at each step (−1: none, the goal itself);
    None for a policy without a plan (route-trained runs, the references)."""
    path_xyt: np.ndarray | None = None
    """(actions + 1, 3) the true pose (x, y metres, θ radians) after each action, the start first, under continuous
    motion (None on the lattice: ``poses`` is the path)."""
    believed_xyt: np.ndarray | None = None
    """(actions + 1, 3) the pose the robot believed at each of them: its navigator's (dead-reckoned, re-localised
    where asked), else the env's dead reckoning of the odometry (None on the lattice, where the two are one)."""


def spl(success: Sequence[bool], shortest: Sequence[float], taken: Sequence[float]) -> float:
    """Success weighted by path length: mean of S_i · l_i / max(p_i, l_i) (1.0 for a perfect agent)."""
    s = np.asarray(success, dtype=np.float64)
    l = np.asarray(shortest, dtype=np.float64)  # noqa: E741
    p = np.asarray(taken, dtype=np.float64)
    if len(s) == 0:
        return float("nan")
    ratio = np.divide(l, np.maximum(p, l), out=np.ones_like(l), where=np.maximum(p, l) > 0)
    return float(np.mean(s * ratio))


def spl_metres(trials: Sequence[TrialResult]) -> float | None:
    """SPL in metres over ``trials``; None when a trial did not measure its metres."""
    shortest, walked = [t.shortest_metres for t in trials], [t.walked_metres for t in trials]
    if not np.all(np.isfinite(shortest + walked)):
        return None
    return spl([t.success for t in trials], shortest, walked)


def soft_spl(shortest: Sequence[float], taken: Sequence[float], final: Sequence[float]) -> float:
    """Soft-SPL: mean of max(0, 1 − d_i / l_i) · l_i / max(p_i, l_i) (1.0 for a perfect agent), in whatever unit the
    three are given (actions, or metres as habitat-lab: :func:`soft_spl_metres`)."""
    l = np.asarray(shortest, dtype=np.float64)  # noqa: E741
    if len(l) == 0:
        return float("nan")
    d, p = np.asarray(final, dtype=np.float64), np.asarray(taken, dtype=np.float64)
    progress = np.clip(1.0 - np.divide(d, l, out=np.zeros_like(l), where=l > 0), 0.0, 1.0)
    ratio = np.divide(l, np.maximum(p, l), out=np.ones_like(l), where=np.maximum(p, l) > 0)
    return float(np.mean(progress * ratio))


def soft_spl_metres(trials: Sequence[TrialResult]) -> float | None:
    """habitat-lab's Soft-SPL, in metres, over ``trials``; None when a trial did not measure its metres."""
    shortest, walked = [t.shortest_metres for t in trials], [t.walked_metres for t in trials]
    final = [t.final_metres for t in trials]
    if not np.all(np.isfinite(shortest + walked + final)):
        return None
    return soft_spl(shortest, walked, final)


def mean_over_successes(values: Sequence[float], success: Sequence[bool]) -> float | None:
    """Mean of ``values`` over the successful trials; None when there is none (printed N/A)."""
    v, s = np.asarray(values, dtype=np.float64), np.asarray(success, dtype=bool)
    return float(v[s].mean()) if s.any() else None


def selector_accuracy(trials: Sequence[TrialResult]) -> float | None:
    """Fraction of steps, over all trials, whose acting region was the true region of the pose."""
    steps = [(t.selected, t.true_regions) for t in trials if t.selected is not None]
    if not steps:
        return None
    hits = sum(int((selected == true).sum()) for selected, true in steps)
    total = sum(len(selected) for selected, _ in steps)
    return hits / total if total else None


def summarize(trials: Sequence[TrialResult]) -> dict[str, Any]:
    """Table II's numbers and ours for one policy's trials (keys: :data:`JSON_KEYS`)."""
    success = [t.success for t in trials]
    n, wins = len(trials), int(sum(success))
    return {
        "trials": n,
        "successes": wins,
        "success_rate": wins / n if n else float("nan"),
        "avg_collisions": mean_over_successes([t.collisions for t in trials], success),
        "avg_length": mean_over_successes([t.actions for t in trials], success),
        "avg_turns": mean_over_successes([int(np.isin(t.taken, TURNS).sum()) for t in trials], success),
        "spl": spl(success, [t.shortest for t in trials], [t.actions for t in trials]),
        "spl_metres": spl_metres(trials),
        "soft_spl": soft_spl([t.shortest for t in trials], [t.actions for t in trials], [t.final_distance for t in trials]),
        "soft_spl_metres": soft_spl_metres(trials),
        "final_distance": float(np.mean([t.final_distance for t in trials])) if n else float("nan"),
        "selector_accuracy": selector_accuracy(trials),
    }
