"""distnav: distributed deep RL for indoor visual navigation.

Importing the package registers the Gymnasium environments ``distnav/Task1-v0``,
``distnav/Task2-v0`` and ``distnav/Nav-v0`` (see :mod:`distnav.env`) without importing them: the
package import stays cheap (no torch, trimesh or pyrender), so ``distnav --help`` is fast.
"""

__version__ = "0.1.0"

from distnav.registration import register_envs as _register_envs  # noqa: E402

_register_envs()
