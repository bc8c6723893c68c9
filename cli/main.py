"""`distnav`: the command-line entry point. Thin: parse, build the config, call the library, print.

Each command imports the library parts it runs inside its own function, so that `distnav --help`
(and a typo's error) loads no torch, trimesh or pyrender.
"""

from __future__ import annotations

import sys

import click

from distnav import __version__
from distnav.errors import DistnavError


class DistnavGroup(click.Group):
    """A click group that turns a :class:`DistnavError` into one line on stderr and its exit status: 2 for
    bad input, 1 for a file that could not be written (:class:`distnav.errors.WriteFailed`)."""

    def invoke(self, ctx):
        try:
            return super().invoke(ctx)
        except DistnavError as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(err.exit_code)


@click.group(cls=DistnavGroup, context_settings={"help_option_names": ["-h", "--help"], "show_default": True})
@click.version_option(__version__, prog_name="distnav")
def main():
    """Distributed deep RL for indoor visual navigation (one A3C per region, a shared encoder)."""
    from distnav.allocator import keep_freed_memory

    keep_freed_memory()


from .scene import scene  # noqa: E402

main.add_command(scene)
# commands from other modules
from .train import plot, train  # noqa: E402
main.add_command(train)
main.add_command(plot)
from .nav import build_db, curve, evaluate  # noqa: E402
main.add_command(build_db)
main.add_command(evaluate)
main.add_command(curve)
from .launch import launch  # noqa: E402
main.add_command(launch)
from .anygoal import episodes, navigate  # noqa: E402
main.add_command(episodes)
main.add_command(navigate)
from .export import export  # noqa: E402
main.add_command(export)
