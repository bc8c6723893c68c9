"""`distnav train` and `distnav plot`: train the region models (or the A3C baseline), plot the curves.

Every TrainConfig field is an option here, with the field's default and its doc line as help; the
profile's values and the resume rules are the library's (distnav.train_config).
"""

from __future__ import annotations

import dataclasses
import sys
import typing
from pathlib import Path

import click

from distnav.config import GOAL_FORMATS, GOAL_FRAMES, field_docs
from distnav.train_config import PROFILES, TrainConfig, goals_values, profile_values
from .options import agent_options, agent_overrides, given_on_command_line, option_type, task_option

SKIP = {"task", "out", "model", "tensorboard"}
"""TrainConfig fields without an option of their own (task, out and the model's are written below)."""
PROFILE_KEYS = set().union(*PROFILES.values())


def _default_text(key: str, default) -> str | bool:
    """The [default: ...] text of an option a profile sets (each profile's value) or an any-goal run's defaults
    change (the value, then theirs)."""
    by_goals = "".join(f"; {value} with --goals {goals}" for goals, value in goals_values(key).items())
    if key not in PROFILE_KEYS:
        return f"{default}{by_goals}" if by_goals else default is not None
    return ", ".join(f"{name}: {value}" for name, value in profile_values(key).items()) + by_goals


def train_config_options(func):
    """One --option per TrainConfig field, defaults and help taken from the dataclass."""
    docs = field_docs(TrainConfig)
    hints = typing.get_type_hints(TrainConfig)
    for f in reversed(dataclasses.fields(TrainConfig)):
        if f.name in SKIP:
            continue
        default = f.default if f.default is not dataclasses.MISSING else None
        help_text = docs.get(f.name, "") + ("  [default: none]" if default is None else "")
        func = click.option(
            f"--{f.name.replace('_', '-')}", f.name, type=option_type(hints[f.name]), default=default,
            show_default=_default_text(f.name, default), help=help_text,
        )(func)
    return func


@click.command()
@task_option
@train_config_options
@click.option("--aux/--no-aux", default=None,
              help="Train the auxiliary decoder that reconstructs the previous frame (--no-aux: the ablation of "
                   "Fig. 11–12)  [default: on; off with --goals any]")
@click.option("--head-last-action/--no-head-last-action", default=None,
              help="Feed the last action's displacement (zeros after a blocked forward) to each head too  "
                   f"[default: {_default_text('model.head_last_action', None)}]")
@click.option("--goal-frame", type=click.Choice(GOAL_FRAMES), default=None,
              help="The frame of the heads' goal input: 'global' (the paper) or 'robot' (the goal relative to the "
                   "robot's pose, dead-reckoned from the start by the navigator)  "
                   "[default: robot with --goals any, else global]")
@click.option("--goal-format", type=click.Choice(GOAL_FORMATS), default=None,
              help="How the goal's position enters the heads: 'cartesian' (x, y: the paper) or 'polar' (distance "
                   "and bearing; robot frame only)  [default: polar in the robot's frame, else cartesian]")
@click.option("--decoder-resolution", type=int, default=None,
              help="Side of the previous frame the auxiliary decoder reconstructs, pixels (a power of two ≥ 4; the "
                   "frame is area-downsampled to it: a smaller target costs fewer FLOPs a frame)  [default: 32, or "
                   "the image side if smaller]")
@click.option("--no-tensorboard", is_flag=True, help="Do not write TensorBoard event files.")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Run directory  [default: runs/<task>/<profile>/<method>, method = regional, regional-noaux, a3c]")
@click.option("--force", is_flag=True, help="Overwrite an existing run directory.")
@click.option("--no-memory-check", is_flag=True,
              help="Start even where the run's estimated peak memory exceeds what this machine has available "
                   "(the estimate: distnav.train.memory; it is printed as the run starts).")
@click.option("--resume", "resume_dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Continue the run in this directory from its last checkpoint (only the budgets may change).")
@agent_options
@click.pass_context
def train(ctx, task, aux, head_last_action, goal_frame, goal_format, decoder_resolution, no_tensorboard, out, force,
          no_memory_check, resume_dir, **kwargs):
    """Train one model per region, all sharing one encoder, with Hogwild A3C (or the A3C baseline: --regions none).

    The shaped profile (the default) learns the built-in tasks in minutes; --profile paper is the
    paper's setting (Eq. 1's sparse reward); how often each crossed each task: experiments/results/REPORT.md.
    Options given on the command line override the profile's values.

    Stops at the first budget reached (--max-frames, --time-budget, --episodes per region; none
    given: 1200 episodes per region). Ctrl-C saves a checkpoint; --resume RUN continues it.
    """
    from distnav.train import trainer
    from distnav.train_config import profile_config
    from distnav.train.distributed import launched_by_torchrun

    echo = lambda text: click.echo(text, err=True)  # noqa: E731
    given = given_on_command_line(ctx, [p.name for p in ctx.command.params
                                        if p.name not in ("resume_dir", "no_memory_check")])
    memory_check = not no_memory_check
    ranked = launched_by_torchrun()  # several machines: torchrun ... -m distnav_cli train ...
    if resume_dir is not None:
        budgets = {k: ctx.params[k] for k in given}
        if ranked:
            result = _run(lambda: trainer.run_ranked(ranked, lambda: trainer.prepare_resume(resume_dir, budgets, memory_check),
                                                         echo))
        else:
            result = _run(lambda: trainer.resume(resume_dir, echo=echo, memory_check=memory_check, **budgets))
    else:
        overrides = agent_overrides(kwargs)
        fields = {k: kwargs[k] for k in given if k in kwargs}
        if aux is not None:
            fields["model.aux"] = aux
        if head_last_action is not None:
            fields["model.head_last_action"] = head_last_action
        if goal_frame is not None:
            fields["model.goal_frame"] = goal_frame
        if goal_format is not None:
            fields["model.goal_format"] = goal_format
        if decoder_resolution is not None:
            fields["model.decoder_resolution"] = decoder_resolution
        cfg = profile_config(kwargs["profile"], task=str(task), out=str(out) if out else "",
                             tensorboard=not no_tensorboard, **{k: v for k, v in fields.items() if k != "profile"})
        if ranked:
            result = _run(lambda: trainer.run_ranked(ranked, lambda: (trainer.prepare(cfg, overrides, force, memory_check),
                                                                        None), echo))
        else:
            result = _run(lambda: trainer.train(cfg, overrides, force=force, echo=echo, memory_check=memory_check))
    if ranked and not ranked.is_main:
        sys.exit(130 if result.status == "interrupted" else 0)  # rank 0 prints the run's summary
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
@click.option("--label", "labels", multiple=True,
              help="Legend label per --run; runs with the same label are drawn as their mean with a min–max band "
                   "(e.g. the seeds of one method)  [default: the run folder's name]")
@click.option("--smooth", type=int, default=20, show_default=True, help="Rolling-mean window, episodes.")
@click.option("--max-episode", type=click.IntRange(min=1), default=None,
              help="Cut the x-axis at this episode (the paper's figures: 1200)  [default: the shortest run's]")
@click.option("--out", type=click.Path(dir_okay=False, path_type=Path), default=Path("training.png"),
              show_default=True, help="Figure file (.png, .pdf, .svg).")
def plot(runs, labels, smooth, max_episode, out):
    """Episode length and total reward against episodes, one row per region, runs overlaid (Fig. 11/12)."""
    from distnav.train.plot import plot_runs

    path = plot_runs(list(runs), out, list(labels) or None, smooth, max_episode=max_episode)
    click.echo(f"wrote {path}")

