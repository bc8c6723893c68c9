"""`distnav train` and `distnav plot`: train the region models (or the A3C baseline), plot the curves.

Every TrainConfig field is an option here, with the field's default and its doc line as help.
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from pathlib import Path

import click
from click.core import ParameterSource

from distnav.train.config import PROFILES, TrainConfig, field_docs, profile_config
from distnav_cli.options import agent_options, agent_overrides, task_option

# TrainConfig fields that get a --option of their own (task, out and model are handled apart).
BUDGETS = ("max_frames", "time_budget", "episodes")
SKIP = {"task", "out", "model", "tensorboard"}


def _option_type(annotation):
    if typing.get_origin(annotation) is typing.Literal:
        return click.Choice(typing.get_args(annotation))
    optional = [a for a in typing.get_args(annotation) if a is not type(None)]  # int | None → int
    return optional[0] if optional else annotation


def train_config_options(func):
    """One --option per TrainConfig field, defaults and help taken from the dataclass."""
    docs = field_docs(TrainConfig)
    hints = typing.get_type_hints(TrainConfig)
    for f in reversed(dataclasses.fields(TrainConfig)):
        if f.name in SKIP:
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        help_text = docs.get(f.name, "")
        if default is None:
            help_text += "  [default: none]"
        func = click.option(
            f"--{f.name.replace('_', '-')}", f.name, type=_option_type(hints[f.name]), default=default,
            show_default=default is not None, help=help_text,
        )(func)
    return func


@click.command()
@task_option
@train_config_options
@click.option("--no-aux", is_flag=True, help="Drop the auxiliary decoder (the ablation of Fig. 11–12).")
@click.option("--head-last-action/--no-head-last-action", default=None,
              help="Feed the last action's displacement (zeros after a blocked forward) to each head too  "
                   "[default: the profile's: off for paper, on for shaped]")
@click.option("--head-bump/--no-head-bump", default=None,
              help="Feed each head a bump bit (1 when the last action moved nothing) too  "
                   "[default: the profile's]")
@click.option("--no-tensorboard", is_flag=True, help="Do not write TensorBoard event files.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Run directory  [default: runs/<task>/<method>, method = regional, a3c, regional-noaux]")
@click.option("--force", is_flag=True, help="Overwrite an existing run directory.")
@click.option("--resume", "resume_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Continue the run in this directory from its last checkpoint (only the budgets may change).")
@agent_options
@click.pass_context
def train(ctx, task, no_aux, head_last_action, head_bump, no_tensorboard, out, force, resume_dir, **kwargs):
    """Train one model per region, all sharing one encoder, with Hogwild A3C (or the A3C baseline: --regions none).

    Stops at the first budget reached (--max-frames, --time-budget, --episodes per region; none
    given: 1200 episodes per region). Ctrl-C saves a checkpoint; --resume RUN continues it.
    """
    from distnav.train import trainer

    echo = lambda text: click.echo(text, err=True)  # noqa: E731
    if resume_dir is not None:
        given = [p.name for p in ctx.command.params
                 if ctx.get_parameter_source(p.name) == ParameterSource.COMMANDLINE
                 and p.name not in BUDGETS + ("resume_dir",)]
        if given:
            from distnav.errors import ConfigError

            names = ", ".join("--" + n.replace("_", "-") for n in given)
            raise ConfigError(f"--resume continues a run as configured; only the budgets can change, not {names}")
        result = _run(lambda: trainer.resume(resume_dir, echo=echo, **{k: kwargs[k] for k in BUDGETS}))
    else:
        overrides = agent_overrides(kwargs)
        profile = kwargs.pop("profile")
        # The profile sets its fields unless the command line gives them.
        fields = {k: v for k, v in kwargs.items()
                  if k not in PROFILES[profile] or ctx.get_parameter_source(k) == ParameterSource.COMMANDLINE}
        for name, value in (("head_last_action", head_last_action), ("head_bump", head_bump)):
            if value is not None:
                fields[f"model.{name}"] = value
        cfg = profile_config(profile, task=str(task), out=str(out) if out else "", tensorboard=not no_tensorboard,
                             **fields)
        cfg = dataclasses.replace(cfg, model=dataclasses.replace(cfg.model, aux=not no_aux))
        result = _run(lambda: trainer.train(cfg, overrides, force=force, echo=echo))
    click.echo(result.summary())
    if result.status == "interrupted":
        sys.exit(130)


def _run(start):
    from distnav.train.trainer import WorkerFailed

    try:
        return start()
    except WorkerFailed as err:
        click.echo(f"error: {err}", err=True)
        sys.exit(1)


@click.command()
@click.option("--run", "runs", multiple=True, required=True, type=click.Path(file_okay=False, path_type=Path),
              help="A run directory (repeat to overlay runs).")
@click.option("--label", "labels", multiple=True, help="Legend label per --run  [default: the run folder's name]")
@click.option("--smooth", type=int, default=20, show_default=True, help="Rolling-mean window, episodes.")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("training.png"),
              show_default=True, help="Figure file (.png, .pdf, .svg).")
def plot(runs, labels, smooth, out):
    """Episode length and total reward against episodes, one row per region, runs overlaid (Fig. 11/12)."""
    from distnav.train.plot import plot_runs

    path = plot_runs(list(runs), out, list(labels) or None, smooth)
    click.echo(f"wrote {path}")
