"""`distnav export`: a trained run → a navigator bundle for the robot side (distnav_runtime)."""

from __future__ import annotations

from pathlib import Path

import click

from distnav.errors import format_bytes
from distnav.nav import RESET, SMOOTH_K, SWITCH_RULES
from .nav import run_dir_type


@click.command()
@click.option("--run", "run_dir", required=True, type=run_dir_type, help="The trained run (after `distnav build-db`).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), required=True,
              help="The bundle's folder (written whole, then renamed into place).")
@click.option("--smooth-k", type=click.IntRange(min=1), default=SMOOTH_K, show_default=True,
              help="The navigator acts with the majority of the selector's last k answers.")
@click.option("--switch-rule", type=click.Choice(SWITCH_RULES), default=RESET, show_default=True,
              help="reset: a region head's LSTM state restarts on entering its region; keep: it persists.")
@click.option("--force", is_flag=True, help="Replace an existing bundle at --out.")
def export(run_dir, out, smooth_k, switch_rule, force):
    """Write a self-contained navigator bundle: ONNX graphs of the encoder (raw uint8 frames in) and the region
    heads (LSTM state in and out), the selector, the region graph for any-goal runs, and manifest.json with
    the camera the policy was trained for and every file's sha256. Load it on the robot with
    `distnav_runtime.Navigator.load(OUT)` (numpy and onnxruntime only)."""
    from distnav.export import export_bundle

    echo = lambda text: click.echo(text, err=True)  # noqa: E731
    result = export_bundle(run_dir, out, force=force, smooth_k=smooth_k, switch_rule=switch_rule, echo=echo)
    for name, size in result.files.items():
        click.echo(f"  {name:14s} {format_bytes(size)}")
    click.echo(f"wrote {result.path} ({format_bytes(result.size)})")
