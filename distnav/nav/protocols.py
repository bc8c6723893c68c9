"""What navigation asks of its parts, written down as :class:`typing.Protocol` classes.

* :class:`Selector` — what the :class:`~distnav.nav.navigator.Navigator` needs of a region selector:
  its ``region_names`` and ``predict(embeddings, images)``. Every selector takes both and reads
  what it classifies (the cnn kind the images, the others the embeddings), so the navigator always
  passes both. :class:`distnav.nav.selector.RegionSelector` and its kinds satisfy it.
* :class:`Policy` — what evaluation (:func:`distnav.nav.trials.run_trials`) needs of a policy: it
  resets and steps a batch of episodes, and says whether a selector chose the region whose head acted.
  The rule: when ``has_selector`` is False, evaluation reads neither ``selected`` nor ``region_names``
  (the trial records no selected regions, and the row has no selector accuracy); when it is True,
  after each ``act_batch`` ``selected`` is the (B,) index into ``region_names`` of the region whose
  head chose each row's action. The Navigator and the reference policies of
  :mod:`distnav.nav.policies` satisfy it.

Both are ``runtime_checkable``: ``isinstance(x, Policy)`` checks that the members exist (not their
signatures), which is what tests/test_navigator.py checks for every implementation.
"""

from __future__ import annotations

from typing import Any, Protocol, Sequence, runtime_checkable

import numpy as np


@runtime_checkable
class Selector(Protocol):
    """Maps a batch of views to the regions whose models should act on them."""

    @property
    def region_names(self) -> Sequence[str]:
        """The regions :meth:`predict` answers with, by index."""
        ...

    def predict(self, embeddings: Any, images: Any = None) -> np.ndarray:
        """(B,) int64 index into ``region_names`` for (B, D) float32 embeddings of the (B, H, W, 3)
        uint8 ``images``; a selector reads whichever of the two it classifies (``images`` may be None
        for one that reads embeddings)."""
        ...


@runtime_checkable
class Policy(Protocol):
    """Acts in ``B`` episodes at once; evaluation's view of the Navigator and the reference policies."""

    @property
    def has_selector(self) -> bool:
        """True when a selector picks the acting region each step (``selected``, ``region_names``)."""
        ...

    @property
    def region_names(self) -> Sequence[str]:
        """The regions ``selected`` indexes (read only when ``has_selector``)."""
        ...

    @property
    def selected(self) -> np.ndarray | None:
        """(B,) int index into ``region_names`` of the region whose head chose each row's last action
        (read only when ``has_selector``; None for a policy without regions)."""
        ...

    def reset(self, batch: int, seed: int | None = None, *, start: np.ndarray | None = None) -> None:
        """Start ``batch`` new episodes; ``seed`` reseeds any sampling (the same seed, the same actions);
        ``start`` (batch, 3): the robots' start poses, x, y metres, θ degrees (for a policy that dead-reckons)."""
        ...

    def act_batch(self, images: np.ndarray, goals: np.ndarray, rows: np.ndarray,
                  last_actions: np.ndarray | None = None) -> np.ndarray:
        """Next actions of the episodes ``rows`` (indices into the batch) from their (n, H, W, 3) uint8
        images, (n, 3) goals and (n, 3) last displacements: (n,) int actions."""
        ...
