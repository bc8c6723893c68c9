"""Options shared by several commands, generated from the config dataclasses where one exists."""

from __future__ import annotations

import dataclasses
import typing

import click
from click.core import ParameterSource

from distnav.config import BUILTIN_TASKS, AgentConfig, field_docs

task_option = click.option(
    "--task", "task", default="1", show_default=True,
    help=f"Task: {', '.join(BUILTIN_TASKS)}, or the path of a task YAML.",
)
backend_option = click.option(
    "--backend", type=click.Choice(["auto", "egl", "osmesa"]), default="auto", show_default=True,
    help="OpenGL backend for headless rendering.",
)
AGENT_FIELDS = tuple(f.name for f in dataclasses.fields(AgentConfig))


def option_type(annotation):
    """The click type of a config field's annotation: a Choice for a Literal, int for ``int | None``."""
    if typing.get_origin(annotation) is typing.Literal:
        return click.Choice(typing.get_args(annotation))
    optional = [a for a in typing.get_args(annotation) if a is not type(None)]
    return optional[0] if optional else annotation


def agent_options(func):
    """--resolution, --step, ... : one option per AgentConfig field, overriding the task's value."""
    docs, hints = field_docs(AgentConfig), typing.get_type_hints(AgentConfig)
    for name in reversed(AGENT_FIELDS):
        func = click.option(f"--{name.replace('_', '-')}", name, type=option_type(hints[name]), default=None,
                            help=f"{docs.get(name, '')}  [default: from the task]")(func)
    return func


def agent_overrides(kwargs: dict) -> dict:
    """Pop the agent options out of a command's kwargs, as load_task overrides."""
    return {k: kwargs.pop(k) for k in AGENT_FIELDS if k in kwargs}


def given_on_command_line(ctx: click.Context, names) -> list[str]:
    """The parameters among ``names`` the user typed (or set through the environment), not defaults."""
    typed = (ParameterSource.COMMANDLINE, ParameterSource.ENVIRONMENT)
    return [n for n in names if ctx.get_parameter_source(n) in typed]
