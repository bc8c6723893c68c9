"""Options shared by several commands."""

from __future__ import annotations

import click

task_option = click.option(
    "--task", "task", default="1", show_default=True, help="Task: 1, 2, real, or the path of a task YAML."
)
backend_option = click.option(
    "--backend", type=click.Choice(["auto", "egl", "osmesa"]), default="auto", show_default=True,
    help="OpenGL backend for headless rendering.",
)


def agent_options(func):
    """--resolution, --step, ... : override any agent/camera field of the task."""
    for name, typ, doc in reversed(
        [
            ("resolution", int, "Image width and height, pixels."),
            ("radius", float, "Agent radius, metres."),
            ("height", float, "Agent height, metres."),
            ("step", float, "Forward step, metres."),
            ("turn-deg", float, "Turn angle, degrees (90 or 45)."),
            ("camera-height", float, "Camera height, metres."),
            ("fov-deg", float, "Field of view, degrees."),
        ]
    ):
        func = click.option(f"--{name}", type=typ, default=None, help=f"{doc} [default: from the task]")(func)
    return func


def agent_overrides(kwargs: dict) -> dict:
    """Pop the agent options out of a command's kwargs, as load_task overrides."""
    keys = ["resolution", "radius", "height", "step", "turn_deg", "camera_height", "fov_deg"]
    return {k: kwargs.pop(k) for k in keys if k in kwargs}
