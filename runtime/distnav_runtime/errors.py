"""The errors every distnav layer raises, down to the robot-side runtime (which imports nothing of distnav).

distnav.errors re-exports them and adds the training stack's own; the CLI prints any :class:`DistnavError`
as one line and exits with its :attr:`~DistnavError.exit_code`.
"""

from __future__ import annotations


class DistnavError(Exception):
    """A problem with the user's input (file, key, value) that the user can fix.

    The message is printed as one line by the CLI, which then exits with :attr:`exit_code`.
    It should name the file and the problem, and where possible say what to do.
    """

    exit_code = 2
    """The CLI's exit status for this error (2: bad input)."""


class ConfigError(DistnavError):
    """An invalid, misspelled or inconsistent configuration value."""


class BundleError(DistnavError):
    """A navigator bundle that cannot be used: missing or altered files, another format version, a frame of
    another size than the policy was trained for."""
