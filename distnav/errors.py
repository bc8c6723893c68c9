"""Errors that reach the user as one line and exit status 2."""


class DistnavError(Exception):
    """A problem with the user's input (file, key, value) that the user can fix.

    The message is printed as one line by the CLI, which then exits with status 2.
    It should name the file and the problem, and where possible say what to do.
    """


class ConfigError(DistnavError):
    """An invalid, misspelled or inconsistent configuration value."""


class SceneError(DistnavError):
    """A missing or corrupt mesh, or a scene whose geometry cannot be used."""


class RenderError(DistnavError):
    """No working OpenGL backend, or a renderer that failed."""
