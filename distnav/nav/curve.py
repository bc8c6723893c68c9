"""Whole-route success against training time: every kept checkpoint of a run, evaluated like Table II.

`distnav train --checkpoint-interval 60 --keep-checkpoints 1000` keeps a checkpoint a minute in
``RUN/checkpoints/``; :func:`evaluate_checkpoints` navigates the task from its start with each of them
and the final ``RUN/checkpoint.pt``, and reports when (wall-clock seconds and frames of training) the
run could cross the whole route, and how well.

A regional checkpoint has no selector of its own (``build-db`` fits one for the final checkpoint only):
each point fits one the way ``build-db --selector`` does, on that checkpoint's encoder — the database
of every cached view embedded, the kinds compared on held-out cells, the best refit on everything —
in a temporary folder, so the run's own ``embeddings.h5`` and ``selector.pt`` are left as they are.
The default kinds are the paper's (kNN, MLP on the embeddings): the fine-tuned CNN costs minutes
per point. The A3C baseline needs no selector.
"""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any, Callable

import numpy as np

from distnav.errors import DistnavError
from distnav.io import atomic_write
from distnav.nav.database import build_database, model_embed_fn
from distnav.nav.metrics import summarize
from distnav.nav.navigator import Navigator
from distnav.nav.selector.fitting import fit_selector, rows_for_heads
from distnav.nav.selector.kinds import EMBEDDING_KINDS
from distnav.nav.settings import CURVE_DEFAULTS
from distnav.nav.trials import make_trial_envs, run_trials
from distnav.runs import RunDir, encoder_digest, load_checkpoint, open_run


def checkpoint_files(run_dir: str | Path, every: int = 1) -> list[Path]:
    """The run's kept checkpoints, oldest first, then ``RUN/checkpoint.pt`` unless it repeats the last one.
    ``every`` N: only every N-th kept checkpoint (the N-th, the 2N-th, …), and always the last one."""
    if every < 1:
        raise DistnavError(f"every: expected a whole number of at least 1, got {every}")
    run = RunDir(Path(run_dir))
    kept = run.kept_checkpoints()
    final = run.checkpoint
    if final.is_file():
        frames = int(load_checkpoint(final).counters["frames"])
        if not kept or int(kept[-1].stem.split("-")[1]) != frames:
            kept.append(final)
    if not kept:
        raise DistnavError(f"{run_dir}: no checkpoint to evaluate (is this a run directory of `distnav train`?)")
    return [path for k, path in enumerate(kept, 1) if k % every == 0 or k == len(kept)]


def evaluate_checkpoints(
    run_dir: str | Path,
    task: Any = None,
    *,
    trials: int = CURVE_DEFAULTS.trials,
    max_steps: int = CURVE_DEFAULTS.max_steps,
    seed: int = CURVE_DEFAULTS.seed,
    smooth_k: int = CURVE_DEFAULTS.smooth_k,
    selector_kinds: tuple[str, ...] = EMBEDDING_KINDS,
    backend: str = "auto",
    precision: str | None = None,
    every: int = 1,
    echo: Callable[[str], None] | None = None,
) -> list[dict]:
    """One point per checkpoint of ``run_dir`` (see the module docstring; ``every`` N: every N-th, and the
    last, :func:`checkpoint_files`), oldest first:
    ``{"checkpoint", "elapsed_s", "frames", "episodes", "selector", "selector_held_out", **summarize(...)}``.

    The trials start at the task's start, with sampled actions from ``seed`` (the same trials for
    every checkpoint and run, as in ``distnav evaluate``)."""
    settings = CURVE_DEFAULTS.replace(trials=trials, max_steps=max_steps, seed=seed, smooth_k=smooth_k)  # checked
    echo = echo or (lambda _: None)
    files = checkpoint_files(run_dir, every)
    envs = None
    points = []
    for k, path in enumerate(files):
        trained = open_run(run_dir, task, precision, checkpoint=path)
        models = trained.models.eval()
        selector, held_out = None, None
        if not trained.single_model:
            with tempfile.TemporaryDirectory(prefix="distnav-curve-") as tmp:
                database = build_database(
                    trained.world, model_embed_fn(models), Path(tmp) / "embeddings.h5", backend=trained.train.backend,
                    seed=seed, encoder_checkpoint=str(path), encoder_sha256=encoder_digest(models.encoder),
                    scene_hash=trained.checkpoint.task_hash, progress=False)
            rows, labels, names = rows_for_heads(database, models.region_names)
            report = fit_selector(database.embeddings[rows], labels, database.cells[rows], names, selector_kinds,
                                  seed=seed)
            selector, held_out = report.selector, report.scores[report.selector.kind].accuracy
        if envs is None:  # every checkpoint of a run navigates the same world
            envs = make_trial_envs(trained.world, settings.lockstep, max_steps, backend, settings.starts,
                                   settings.motion_options())
        navigator = Navigator(models, selector, smooth_k=smooth_k, seed=seed,
                              mask_blocked=trained.train.mask_blocked)
        summary = summarize(run_trials(navigator, envs, trials, seed=seed, progress=False))
        counters = trained.checkpoint.counters
        point = {"checkpoint": path.name, "elapsed_s": float(counters.get("elapsed_s", 0.0)),
                 "frames": int(counters["frames"]), "episodes": [int(n) for n in counters["episodes"]],
                 "selector": None if selector is None else selector.kind, "selector_held_out": held_out, **summary}
        points.append(point)
        echo(f"  {Path(run_dir).name} {k + 1}/{len(files)}: {point['elapsed_s'] / 60:.1f} min, "
             f"{point['frames']:,} frames → {point['successes']}/{point['trials']} (SPL {point['spl']:.3f})")
    return points


def plot_success_against_time(panels: dict[str, dict[str, list[list[dict]]]], out: str | Path, trials: int,
                              dpi: int = 90) -> Path:
    """Whole-route success rate against minutes of training: one panel per key of ``panels`` (e.g. a
    profile), one line per label in it (e.g. a method) drawn as the mean over its runs (lists of
    :func:`evaluate_checkpoints` points) with a min–max band; the k-th points of the runs are averaged,
    at their mean time."""
    import matplotlib  # heavy, and only the figure needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not panels:
        raise DistnavError("plot: no evaluated checkpoints to draw")
    fig, axes = plt.subplots(1, len(panels), figsize=(4.2 * len(panels), 3.3), squeeze=False, sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    labels = list(dict.fromkeys(label for groups in panels.values() for label in groups))
    for ax, (title, groups) in zip(axes[0], panels.items()):
        for label, runs in groups.items():
            n = min(len(points) for points in runs)
            minutes = np.array([[p["elapsed_s"] / 60 for p in points[:n]] for points in runs]).mean(axis=0)
            success = np.array([[100 * p["success_rate"] for p in points[:n]] for points in runs])
            colour = colours[labels.index(label) % len(colours)]
            if len(runs) > 1:
                ax.fill_between(minutes, success.min(axis=0), success.max(axis=0), color=colour, alpha=0.2, linewidth=0)
            ax.plot(minutes, success.mean(axis=0), marker="o", markersize=3, color=colour, linewidth=1.8,
                    label=f"{label} ({len(runs)} runs)" if len(runs) > 1 else label)
        ax.set_title(title)
        ax.set_xlabel("training time (min)")
        ax.set_ylim(-3, 103)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    axes[0][0].set_ylabel(f"whole-route success (%, {trials} trials)")
    fig.tight_layout()
    out = Path(out)
    atomic_write(out, lambda tmp: fig.savefig(tmp, dpi=dpi, format=out.suffix.lstrip(".") or "png"))
    plt.close(fig)
    return out
