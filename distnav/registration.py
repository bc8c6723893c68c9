"""The Gymnasium ids of distnav, registered by entry-point string: registering imports gymnasium's registry
only, not the env module (and so not trimesh, pyrender or h5py); ``gymnasium.make`` imports it on first use."""

from __future__ import annotations

from gymnasium.envs.registration import register, registry

ENV_IDS = {
    "distnav/Task1-v0": {"task": 1},
    "distnav/Task2-v0": {"task": 2},
    "distnav/Task3-v0": {"task": 3},
    "distnav/Nav-v0": {},
}
"""Environment id → the NavEnv keyword arguments it stands for (``Nav-v0`` takes ``task=`` from make)."""


def register_envs() -> None:
    """Register the distnav environments with Gymnasium (idempotent)."""
    for env_id, kwargs in ENV_IDS.items():
        if env_id not in registry:
            register(id=env_id, entry_point="distnav.env:NavEnv", kwargs=kwargs, disable_env_checker=True)
