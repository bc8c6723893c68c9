"""Options shared by several commands, generated from the config dataclasses where one exists."""

from __future__ import annotations

import dataclasses
import typing

import click
from click.core import ParameterSource

from distnav.config import ACTUATION_NOISE, BUILTIN_TASKS, MOTIONS, PAPER_ENV, VIEW_KINDS, AgentConfig, field_docs

task_option = click.option(
    "--task", "task", default="1", show_default=True,
    help=f"Task: {', '.join(BUILTIN_TASKS)}, or the path of a task YAML.",
)
backend_option = click.option(
    "--backend", type=click.Choice(["auto", "egl", "osmesa"]), default="auto", show_default=True,
    help="OpenGL backend for headless rendering.",
)
AGENT_FIELDS = tuple(f.name for f in dataclasses.fields(AgentConfig))


def motion_options(func):
    """--motion, --actuation-noise, --noise-multiplier, --views and --relocalise of an evaluation or a walk
    (distnav.world.motion): the robot the trials move, whatever the run was trained with."""
    func = click.option("--relocalise", is_flag=True,
                        help="With --motion continuous: correct the dead-reckoned pose every step from the run's "
                             "embedding database (what heads that read the goal relative to the robot use).")(func)
    func = click.option("--views", type=click.Choice(VIEW_KINDS), default=PAPER_ENV.views, show_default=True,
                        help="With --motion continuous: what the camera sees — the view of the lattice pose the "
                             "true pose reads as (up to 0.28 m and 45° off), or dense: the nearest of finer "
                             "positions and headings (at most 0.14 m and 11.25° off; rendered once).")(func)
    func = click.option("--noise-multiplier", type=float, default=PAPER_ENV.noise_multiplier, show_default=True,
                        help="With --motion continuous: scales the actuation and odometry noise (0: noiseless).")(func)
    func = click.option("--actuation-noise", type=click.Choice(ACTUATION_NOISE), default=PAPER_ENV.actuation_noise,
                        show_default=True,
                        help="With --motion continuous: each command's noise — gaussian (RoboTHOR's σ: 2 % of a "
                             "step, 0.5° a turn) or robot (habitat-sim's LoCoBot figures, with their drift).")(func)
    return click.option("--motion", type=click.Choice(MOTIONS), default=PAPER_ENV.motion, show_default=True,
                        help="How the robot moves: lattice (exact cells and turns) or continuous (noisy commands, "
                             "stopped at contact, the goal read from odometry).")(func)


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
