"""Navigation: the embedding database, the region selector, the navigator and evaluation."""

SMOOTH_K = 5
"""Selector answers a run's navigator votes over by default (distnav.nav.navigator explains why)."""
STARTS = ("task", "random")
"""Where evaluation trials start: the task's start, or seeded random poses (distnav.nav.evaluate)."""
