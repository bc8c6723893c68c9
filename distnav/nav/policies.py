"""Reference policies for evaluation's reference rows and for scripted tests.

Each satisfies :class:`distnav.nav.protocols.Policy` without a selector (``has_selector`` False):
the shortest-path oracle, a uniformly random policy, and a constant action.
"""

from __future__ import annotations

import numpy as np

from distnav.env import ACTION_NAMES


class _NoSelector:
    """The :class:`~distnav.nav.protocols.Policy` members of a policy without regions."""

    has_selector = False
    region_names: tuple[str, ...] = ()
    selected = None


class OraclePolicy(_NoSelector):
    """The shortest-path oracle: each env's next action along a shortest path (the env's own oracle)."""

    name = "shortest-path oracle"

    def __init__(self, envs: list):
        self.envs = envs

    def reset(self, batch: int, seed: int | None = None, start=None) -> None:
        pass

    def act_batch(self, images, goals, rows, last_actions=None) -> np.ndarray:
        return np.array([self.envs[i].unwrapped.oracle_action() for i in rows], dtype=np.int64)


class RandomPolicy(_NoSelector):
    """Uniformly random actions from a seeded generator."""

    name = "uniform random"

    def __init__(self, num_actions: int = len(ACTION_NAMES)):
        self.num_actions = num_actions
        self.rng = np.random.default_rng(0)

    def reset(self, batch: int, seed: int | None = None, start=None) -> None:
        self.rng = np.random.default_rng(seed)

    def act_batch(self, images, goals, rows, last_actions=None) -> np.ndarray:
        return self.rng.integers(0, self.num_actions, size=len(rows))


class ConstantPolicy(_NoSelector):
    """The same action every step (always-forward walks into the first wall)."""

    def __init__(self, action: int):
        self.action = int(action)
        self.name = f"always {ACTION_NAMES[self.action]}"

    def reset(self, batch: int, seed: int | None = None, start=None) -> None:
        pass

    def act_batch(self, images, goals, rows, last_actions=None) -> np.ndarray:
        return np.full(len(rows), self.action, dtype=np.int64)
