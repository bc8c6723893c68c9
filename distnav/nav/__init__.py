"""Navigation: the embedding database, the region selector, the navigator and evaluation."""

from distnav_runtime.rules import RESET, SWITCH_RULES  # noqa: F401  (re-exported: spelled once, in the runtime)

SMOOTH_K = 5
"""Selector answers a run's navigator votes over by default (distnav.nav.navigator explains why)."""
STARTS = ("task", "random")
"""Where evaluation trials start: the task's start, or seeded random poses (distnav.nav.evaluate)."""
EPISODE_MIN_ACTIONS = 10
"""Fewest actions between the start and the goal of an evaluation episode (distnav.nav.episodes)."""
VIDEOS = 5
"""Episodes of each run `distnav evaluate --video-dir` writes without --videos (distnav.nav.video)."""
