"""`distnav launch`: torchrun with distnav's defaults, and a failure to start said in one line.

    distnav launch --nnodes 2 --nproc-per-node 1 --rdzv-endpoint HOST:29400 train --task 3 ...

is ``torchrun --nnodes 2 --nproc-per-node 1 --rdzv-backend c10d --rdzv-endpoint HOST:29400
--rdzv-conf join_timeout=60 -m distnav_cli train --task 3 ...``: torch's own launcher (called as a
library, :func:`torch.distributed.run.run`), with the c10d rendezvous and a one-minute wait for the
other machines unless given. Where plain torchrun answers a rendezvous that cannot form (a wrong
endpoint, a machine that never comes) with its traceback after ten minutes, this prints one line and
exits with status 2; a rank that fails has printed its own line, and this adds which one, status 1.
"""

from __future__ import annotations

import os
import sys

import click

from distnav.errors import DistnavError

JOIN_TIMEOUT_S = 60
"""Seconds the rendezvous waits for every machine, unless --rdzv-conf join_timeout=... says otherwise."""
COMMANDS = ("train",)
"""The distnav commands that run on several ranks."""


def torchrun_arguments(args: list[str]) -> tuple[list[str], str]:
    """``distnav launch`` arguments → torchrun's, with distnav's defaults; and the distnav command."""
    split = next((i for i, a in enumerate(args) if a in COMMANDS), None)
    if split is None:
        raise DistnavError("launch: give torchrun's options, then the command to run on every rank, e.g. "
                           "`distnav launch --nnodes 2 --rdzv-endpoint HOST:29400 train --task 3`")
    options, command = args[:split], args[split:]

    def given(name: str) -> bool:
        spellings = (name, "--" + name[2:].replace("-", "_"))  # torchrun takes --rdzv-conf and --rdzv_conf
        return any(o in spellings or o.startswith(tuple(s + "=" for s in spellings)) for o in options)

    if not given("--standalone") and not given("--rdzv-backend"):
        options += ["--rdzv-backend", "c10d"]
    if not given("--rdzv-conf"):
        options += ["--rdzv-conf", f"join_timeout={JOIN_TIMEOUT_S}"]
    return [*options, "-m", "distnav_cli", *command], command[0]


def _one_line(err: BaseException) -> str:
    text = " ".join(str(err).split())
    return text.split(". ")[0][:200] if text else type(err).__name__


@click.command(context_settings={"ignore_unknown_options": True, "allow_interspersed_args": False})
@click.argument("args", nargs=-1, type=click.UNPROCESSED)
def launch(args):
    """Run `distnav train` on several machines (or ranks): torchrun's options, then the command.

    Defaults: --rdzv-backend c10d, --rdzv-conf join_timeout=60. A rendezvous that cannot form fails
    in one line (status 2); `torchrun ... -m distnav_cli train ...` works as well."""
    # torch's C++ log off in this process (a TCP store retrying a wrong endpoint prints screens of stack frames;
    # the exception that follows is said in one line below). It is read once, as torch loads: the ranks get the
    # environment as it was.
    level = os.environ.get("TORCH_CPP_LOG_LEVEL")
    os.environ["TORCH_CPP_LOG_LEVEL"] = level or "FATAL"
    import torch  # noqa: F401
    if level is None:
        del os.environ["TORCH_CPP_LOG_LEVEL"]
    from torch.distributed import run as torchrun
    from torch.distributed.elastic.multiprocessing.api import SignalException
    from torch.distributed.elastic.multiprocessing.errors import ChildFailedError
    from torch.distributed.elastic.rendezvous.api import RendezvousError, RendezvousTimeoutError

    argv, command = torchrun_arguments(list(args))
    parsed = torchrun.parse_args(argv)
    where = "one machine (--standalone)" if parsed.standalone else parsed.rdzv_endpoint or "the default endpoint"
    try:
        torchrun.run(parsed)
    except RendezvousTimeoutError:
        join = dict(kv.split("=", 1) for kv in parsed.rdzv_conf.split(",") if "=" in kv).get("join_timeout", "600")
        raise DistnavError(f"launch: the rendezvous at {where} did not form: not all {parsed.nnodes} machine(s) "
                           f"joined within {join} s (is `distnav launch` running on every machine, with the same "
                           "--rdzv-endpoint?)") from None
    except RendezvousError as err:
        raise DistnavError(f"launch: the rendezvous at {where} failed: {_one_line(err)} (is the endpoint right, "
                           "and is `distnav launch` running on the machine it names?)") from None
    except ChildFailedError as err:
        rank, failure = err.get_first_failure()  # the earliest: the others stopped because of it
        click.echo(f"error: launch: rank {rank} of `distnav {command}` exited with status "
                   f"{failure.exitcode} (its own error is above)", err=True)
        sys.exit(1)
    except SignalException as err:
        click.echo(f"launch: stopped by signal {err.sigval.name}", err=True)
        sys.exit(128 + int(err.sigval))
