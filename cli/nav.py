"""`distnav build-db`, `distnav evaluate` and `distnav curve`: the embedding database and selector of a run,
Table II, and whole-route success against training time."""

from __future__ import annotations

from pathlib import Path

import click

from distnav.config import PRECISIONS
from distnav.nav import STARTS, SWITCH_RULES, VIDEOS
from distnav.nav.settings import CURVE_DEFAULTS, DEFAULTS, EvaluationSettings
from distnav.train_config import AFTER_HIT
from .options import backend_option, motion_options, task_option

run_dir_type = click.Path(file_okay=False, path_type=Path)
precision_option = click.option(
    "--precision", type=click.Choice(PRECISIONS), default=None,
    help="Numeric precision of the encoder and heads (bf16: autocast on CPUs with bf16 matrix engines)  "
         "[default: the run's training precision]")


@click.command("build-db")
@click.option("--run", "run_dir", type=run_dir_type, required=True, help="Run directory of `distnav train`.")
@click.option("--extra", type=int, default=0, show_default=True,
              help="Extra live renders at random off-grid positions and headings, besides every cached pose.")
@click.option("--selector", "kind", type=click.Choice(["auto", "embedding", "knn", "mlp", "cnn"]),
              default="auto", show_default=True,
              help="Selector kind; auto compares kNN, the MLP and the fine-tuned CNN on held-out cells and keeps "
              "the best; embedding compares only the paper's two (kNN, MLP on the database embeddings).")
@click.option("--holdout", type=float, default=0.2, show_default=True,
              help="Fraction of cells held out to score selectors.")
@click.option("--seed", type=int, default=0, show_default=True,
              help="Seed of the off-grid views, the split and the MLP.")
@click.option("--batch-size", type=int, default=256, show_default=True, help="Images per encoder forward pass.")
@click.option("--dense-views", is_flag=True,
              help="Also embed the denser views (positions ≤ 0.2 m apart, 16 headings; rendered first if missing) "
                   "into RUN/embeddings-dense.h5, which --relocalise and the exported bundle then correct the pose "
                   "with.")
@click.option("--backend", type=click.Choice(["auto", "egl", "osmesa"]), default=None,
              help="OpenGL backend  [default: the run's]")
@precision_option
def build_db(run_dir, extra, kind, holdout, seed, batch_size, dense_views, backend, precision):
    """Embed every scene image with the run's shared encoder into RUN/embeddings.h5 and fit the model selector."""
    from distnav.nav.database import build_run_database
    from distnav.nav.selector import EMBEDDING_KINDS, KINDS, fit_run_selector
    from distnav.runs import SELECTOR_NAME, open_run

    run = open_run(run_dir, precision=precision)
    click.echo(f"{run_dir}: {run.method} run on task '{run.world.task.name}', "
               f"{run.world.num_poses} cached poses + {extra} off-grid views", err=True)
    db = build_run_database(run, extra=extra, seed=seed, backend=backend, batch_size=batch_size)
    click.echo(f"wrote {db.path}: {len(db)} embeddings of size {db.embeddings.shape[1]} "
               f"over {len(db.region_names)} regions")
    if dense_views:
        dense = build_run_database(run, backend=backend, batch_size=batch_size, views="dense")
        click.echo(f"wrote {dense.path}: {len(dense)} embeddings of the denser views, for re-localisation")
    if run.single_model:
        click.echo("selector: not needed (one model for the whole task, as in the A3C baseline)")
        return
    kinds = {"auto": KINDS, "embedding": EMBEDDING_KINDS}.get(kind, (kind,))
    report = fit_run_selector(run_dir, db, kinds, holdout, seed, run)
    click.echo(report.format())
    click.echo(f"wrote {run_dir / SELECTOR_NAME} ({report.best})")


@click.command()
@task_option
@click.option("--run", "runs", multiple=True, type=run_dir_type,
              help="Run directory (repeat for several)  [default: every trained run among runs/<task>/<profile>/<method>]")
@click.option("--trials", type=int, default=DEFAULTS.trials, show_default=True, help="Trials per run.")
@click.option("--starts", type=click.Choice(STARTS), default=DEFAULTS.starts, show_default=True,
              help="Where trials start: the task's start, or random poses (the same for every run) anywhere "
                   "the goal can be reached from.")
@click.option("--max-steps", type=int, default=DEFAULTS.max_steps, show_default=True,
              help="Actions before a trial fails.")
@click.option("--seed", type=int, default=DEFAULTS.seed, show_default=True,
              help="Seed of the sampled actions (the same seed and --batch give the same trials).")
@click.option("--smooth-k", type=int, default=DEFAULTS.smooth_k, show_default=True,
              help="Act with the majority of the selector's last k answers (1: the paper's per-frame choice).")
@click.option("--switch-rule", type=click.Choice(SWITCH_RULES), default=DEFAULTS.switch_rule, show_default=True,
              help="reset: a region head's LSTM state restarts on entering its region; keep: it persists.")
@click.option("--batch", type=int, default=DEFAULTS.batch, show_default=True, help="Trials stepped in lockstep.")
@click.option("--episodes", "episodes", type=click.Path(exists=True, dir_okay=False), default=DEFAULTS.episodes,
              help="An episodes file (`distnav episodes`): each row plays its episodes, their starts and goals "
                   "(--trials and --starts are then unused); the table adds Soft-SPL by doors on the shortest path.")
@click.option("--bundle", "bundles", multiple=True, type=click.Path(file_okay=False, path_type=Path),
              help="A navigator bundle (`distnav export`) to evaluate through the robot-side runtime, beside "
                   "any --run (repeat for several; its own vote and switch rule, from its manifest).")
@click.option("--greedy", is_flag=True, help="Take each step's most likely action instead of sampling it.")
@click.option("--temperature", type=float, default=DEFAULTS.temperature, show_default=True,
              help="Sample each action from softmax(logits / temperature): below 1 sharper, toward --greedy.")
@click.option("--after-hit", type=click.Choice(AFTER_HIT), default=None,
              help="After a forward that moved the robot nowhere: 'turn' masks forward, 'any' lets the policy "
                   "choose it again  [default: as each run was trained]")
@click.option("--no-references", is_flag=True, help="Skip the shortest-path oracle and uniform random rows.")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the numbers as JSON.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="PNG of the trajectories on the top-down map, coloured by the selected region.")
@click.option("--gif", "gif_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="GIF of one trial of the first run: first-person frames beside the map.")
@click.option("--video-dir", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Write episode videos here, one sub-folder per run: the camera frame beside the map, the path, "
                   "the region voted, the plan's next door, the action (MP4 with the 'video' extra, else GIF).")
@click.option("--videos", "video_count", type=click.IntRange(min=1), default=None,
              help=f"Episodes of each run written to --video-dir, its first ones  [default: {VIDEOS}]")
@click.option("--failures-first", is_flag=True, help="With --video-dir: the failed episodes first, then the others.")
@motion_options
@backend_option
@precision_option
def evaluate(task, runs, trials, starts, max_steps, seed, smooth_k, switch_rule, batch, episodes, bundles, greedy,
             temperature, after_hit, no_references, json_path, plot_path, gif_path, video_dir, video_count, failures_first, motion,
             actuation_noise, noise_multiplier, views, relocalise, backend, precision):
    """Navigate the whole route with each run and print Table II (success, hitting times, length, SPL, ...)."""
    from distnav.errors import ConfigError
    from distnav.nav import evaluate as ev
    from distnav.nav import figures, video

    if video_dir is None and (video_count is not None or failures_first):
        raise ConfigError("--videos and --failures-first choose the episodes --video-dir writes: add --video-dir DIR")
    echo = lambda text: click.echo(text, err=True)  # noqa: E731
    settings = EvaluationSettings(trials=trials, max_steps=max_steps, seed=seed, smooth_k=smooth_k,
                                  switch_rule=switch_rule, batch=batch, starts=starts, episodes=episodes,
                                  sample=not greedy, motion=motion, actuation_noise=actuation_noise,
                                  noise_multiplier=noise_multiplier, views=views, relocalise=relocalise,
                                  temperature=temperature, after_hit=after_hit)
    report = ev.evaluate(task, list(runs) or None, settings, references=not no_references, backend=backend,
                         echo=echo, precision=precision, bundles=list(bundles))
    click.echo(report.to_markdown())
    if json_path is not None:
        click.echo(f"wrote {ev.write_json(report, json_path)}", err=True)
    if plot_path is not None:
        click.echo(f"wrote {figures.save_plot(report, plot_path)}", err=True)
    if gif_path is not None:
        click.echo(f"wrote {figures.save_gif(report, gif_path, backend=backend)}", err=True)
    if video_dir is not None:
        count = VIDEOS if video_count is None else video_count
        written = video.write_report_videos(report, video_dir, count, failures_first, backend)
        hint = "" if video.mp4_available() else " as GIF (MP4 needs the video extra: pip install 'distnav[video]')"
        click.echo(f"wrote {len(written)} episode videos{hint} under {video_dir}", err=True)


@click.command()
@task_option
@click.option("--run", "runs", multiple=True, required=True, type=run_dir_type,
              help="Run directory; every checkpoint it kept in RUN/checkpoints/ and its last (repeat for several).")
@click.option("--trials", type=click.IntRange(min=1), default=CURVE_DEFAULTS.trials, show_default=True,
              help="Trials per checkpoint.")
@click.option("--max-steps", type=click.IntRange(min=1), default=CURVE_DEFAULTS.max_steps, show_default=True,
              help="Actions before a trial fails.")
@click.option("--seed", type=int, default=CURVE_DEFAULTS.seed, show_default=True,
              help="Seed of the sampled actions and the selectors.")
@click.option("--smooth-k", type=click.IntRange(min=1), default=CURVE_DEFAULTS.smooth_k, show_default=True,
              help="Act with the majority of the selector's last k answers.")
@click.option("--every", type=click.IntRange(min=1), default=1, show_default=True,
              help="Evaluate every N-th kept checkpoint, and the last (a long run's curve in fewer points).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Also write the points as JSON.")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="PNG of whole-route success against training time, one line per run.")
@backend_option
@precision_option
def curve(task, runs, trials, max_steps, seed, smooth_k, every, json_path, plot_path, backend, precision):
    """Whole-route success of every kept checkpoint against training time (train with --checkpoint-interval 60
    --keep-checkpoints 1000 to keep one a minute); a regional checkpoint gets a kNN/MLP selector fit on its own
    encoder, in a temporary folder."""
    import json

    from distnav.io import atomic_write
    from distnav.nav.curve import evaluate_checkpoints, plot_success_against_time

    echo = lambda text: click.echo(text, err=True)  # noqa: E731
    settings = CURVE_DEFAULTS.replace(trials=trials, max_steps=max_steps, seed=seed, smooth_k=smooth_k)
    result = {"task": str(task), "settings": settings.curve_recorded(), "runs": {}}
    click.echo("| run | checkpoint | minutes | frames | success | SPL |\n|---|---|---|---|---|---|")
    for run in runs:
        points = evaluate_checkpoints(run, task, trials=trials, max_steps=max_steps, seed=seed, smooth_k=smooth_k,
                                      backend=backend, precision=precision, every=every, echo=echo)
        result["runs"][str(run)] = {"run": str(run), "points": points}
        for p in points:
            click.echo(f"| {run} | {p['checkpoint']} | {p['elapsed_s'] / 60:.1f} | {p['frames']:,} | "
                       f"{p['successes']}/{p['trials']} | {p['spl']:.3f} |")
    if json_path is not None:
        text = json.dumps(result, indent=2) + "\n"
        atomic_write(json_path, lambda tmp: tmp.write_text(text), size=len(text.encode()), what="curve JSON")
        echo(f"wrote {json_path}")
    if plot_path is not None:
        panels = {f"task {task}": {str(run): [result["runs"][str(run)]["points"]] for run in runs}}
        echo(f"wrote {plot_success_against_time(panels, plot_path, trials)}")
