"""Navigation: the embedding database, the region selector, the navigator and evaluation."""

SMOOTH_K = 5
"""Selector answers a run's navigator votes over by default (distnav.nav.navigator explains why)."""
STARTS = ("task", "random")
"""Where evaluation trials start: the task's start, or seeded random poses (distnav.nav.evaluate)."""
SWITCH_RULES = ("reset", "keep")
"""What a region head's LSTM state does when the navigator switches to it (distnav.nav.navigator explains)."""
EPISODE_MIN_ACTIONS = 10
"""Fewest actions between the start and the goal of an evaluation episode (distnav.nav.episodes)."""
VIDEOS = 5
"""Episodes of each run `distnav evaluate --video-dir` writes without --videos (distnav.nav.video)."""
