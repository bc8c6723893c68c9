"""distnav: distributed deep RL for indoor visual navigation.

Importing the package registers the Gymnasium environments ``distnav/Task1-v0``,
``distnav/Task2-v0`` and ``distnav/Nav-v0`` (see :mod:`distnav.env`).
"""

__version__ = "0.1.0"

from distnav.env import register_envs as _register_envs  # noqa: E402

_register_envs()
