"""The Hogwild A3C trainer: checks everything, spawns the workers, watches them, writes the run directory.

``train(cfg)`` (and ``resume(run_dir)``) do, in the main process:

1. resolve the task, the regions and the run directory, and check them — a run that cannot start
   fails here, before anything is spawned, with one :class:`ConfigError` line;
2. build the observation cache, then the shared model (encoder, decoder, one head per region) and
   the shared optimizer, in shared memory;
3. spawn ``workers_per_region`` worker processes per region (distnav.train.worker);
4. watch: episodes.csv and TensorBoard from the workers' messages, a progress line, periodic
   checkpoints, the time budget, dead workers; stop cleanly at the first budget reached, on
   Ctrl-C, or when a worker fails (its traceback is printed and :class:`WorkerFailed` raised).

Run directory (``--out``, default ``runs/<task>/<method>``)::

    config.yaml          the resolved task and TrainConfig, seeds, versions
    checkpoint.pt        the latest checkpoint (periodic or final)
    checkpoints/         the last few periodic checkpoints, frames-<N>.pt
    episodes.csv         one row per finished episode
    tensorboard/         event files (when the tensorboard package is installed)
"""

from __future__ import annotations

import collections
import csv
import dataclasses
import datetime
import multiprocessing as mp
import os
import queue
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import torch
import yaml

from distnav import __version__
from distnav.config import RegionConfig, TaskConfig, from_dict, load_task, load_yaml, to_dict
from distnav.errors import ConfigError
from distnav.model import RegionModels
from distnav.train.checkpoint import Checkpoint, load_checkpoint, save_checkpoint, task_hash
from distnav.train.config import A3C_HEAD, TrainConfig, format_duration
from distnav.train.shared_optim import make_optimizer
from distnav.train.worker import SharedCounters, WorkerSpec, run_worker
from distnav.world.scene import atomic_write

EPISODE_FIELDS = ["worker", "region", "episode", "length", "return", "success", "collisions", "frames", "wall_time"]
RUN_FILES = ["config.yaml", "checkpoint.pt", "checkpoints", "episodes.csv", "tensorboard"]
ROLLING = 100
"""Episodes the rolling success rate of the progress line and the summary is taken over."""


class WorkerFailed(RuntimeError):
    """A worker process raised or was killed; the run stopped (a checkpoint was still written)."""


@dataclass
class TrainResult:
    """What a finished (or stopped) run reports."""

    run_dir: Path
    status: str
    """'budget', 'interrupted' or 'failed'."""
    reason: str
    frames: int
    elapsed_s: float
    episodes: dict[str, int]
    success: dict[str, float]
    """Rolling success rate of each region over its last episodes."""
    checkpoint: Path

    def summary(self) -> str:
        fps = self.frames / max(self.elapsed_s, 1e-9)
        lines = [
            f"{self.status}: {self.reason}; {self.frames:,} frames in {format_duration(self.elapsed_s)} ({fps:,.0f} frames/s)"
        ]
        for head, n in self.episodes.items():
            rate = self.success.get(head)
            rate_text = "-" if rate is None else f"{100 * rate:.0f}%"
            lines.append(f"  {head:16s} {n:7,d} episodes   success (last {ROLLING}) {rate_text}")
        lines.append(f"checkpoint: {self.checkpoint}")
        return "\n".join(lines)


@dataclass
class RunSetup:
    """A run, checked and ready to spawn."""

    cfg: TrainConfig
    task: TaskConfig
    run_dir: Path
    heads: list[str]
    specs: list[WorkerSpec] = field(default_factory=list)
    task_hash: str = ""


# -------------------------------------------------------------------------------------------- preparing a run
def load_regions_file(path: str | Path, task: TaskConfig) -> TaskConfig:
    """The task with its regions replaced by a user's regions YAML (a list, or a mapping with ``regions``)."""
    data = load_yaml(Path(path))
    if isinstance(data, dict) and "regions" in data:
        extra = set(data) - {"regions"}
        if extra:
            raise ConfigError(f"{path}: unknown key(s) {', '.join(sorted(extra))} (a regions file holds 'regions' only)")
        data = data["regions"]
    if not isinstance(data, list) or not data:
        raise ConfigError(f"{path}: expected a list of regions, e.g. '- {{name: hall, box: [0, 0, 5, 4]}}'")
    regions = [from_dict(RegionConfig, item, f"{path}: regions[{i}]") for i, item in enumerate(data)]
    replaced = dataclasses.replace(task, regions=regions)
    replaced.validate(f"{path}: ")
    return replaced


def _check_run_dir(run_dir: Path, force: bool) -> None:
    existing = [name for name in RUN_FILES if (run_dir / name).exists()]
    if existing and not force:
        raise ConfigError(
            f"{run_dir}: a run already exists here ({', '.join(existing)}); continue it with --resume {run_dir}, "
            "overwrite it with --force, or choose another --out"
        )
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
        probe = run_dir / ".write-test"
        probe.write_text("ok")
        probe.unlink()
    except OSError as err:
        raise ConfigError(f"{run_dir}: cannot write the run directory ({err.strerror or err})") from None
    if force:
        for name in existing:
            target = run_dir / name
            shutil.rmtree(target) if target.is_dir() else target.unlink()


def _worker_specs(cfg: TrainConfig, task: TaskConfig, heads: list[str], start_time: float) -> list[WorkerSpec]:
    """K workers per region; the baseline runs the same number over the whole task."""
    specs = []
    total = cfg.workers_per_region * len(task.regions)
    for rank in range(total):
        if cfg.regions == "none":
            head, region = A3C_HEAD, None
        else:
            region = task.regions[rank // cfg.workers_per_region].name
            head = region
        specs.append(WorkerSpec(rank, head, heads.index(head), region, task, cfg, start_time))
    return specs


def _check_world(setup: RunSetup) -> None:
    """Load the world and open one env per region without rendering: bad scenes or regions fail here."""
    from distnav.env import NavEnv, load_world

    world = load_world(setup.task)
    setup.task_hash = task_hash(world)
    cfg = setup.cfg
    for region in sorted({s.region for s in setup.specs}, key=str):
        NavEnv(setup.task, region=region, cache=False, world=world, **cfg.env_kwargs()).close()


def prepare(cfg: TrainConfig, agent_overrides: dict | None = None, force: bool = False) -> RunSetup:
    """Resolve and check a new run: task, regions, world, run directory. Nothing is spawned."""
    cfg.validate("train")
    task = load_task(cfg.task, **(agent_overrides or {}))
    if task.source:  # saved in config.yaml: resume, build-db and evaluate may run from another folder
        task = dataclasses.replace(task, source=str(Path(task.source).resolve()))
    if cfg.regions not in ("task", "none"):
        task = load_regions_file(cfg.regions, task)
    heads = [A3C_HEAD] if cfg.regions == "none" else task.region_names
    run_dir = Path(cfg.out) if cfg.out else Path("runs") / (task.name or "task") / cfg.method
    resolved = dataclasses.replace(
        cfg.with_default_budget(),
        out=str(run_dir),
        eps=cfg.optimizer_eps,
        model=dataclasses.replace(cfg.model, resolution=task.agent.resolution),
    )
    resolved.validate("train")
    setup = RunSetup(resolved, task, run_dir, heads)
    setup.specs = _worker_specs(resolved, task, heads, 0.0)
    _check_world(setup)
    _check_run_dir(run_dir, force)
    return setup


def read_run_config(run_dir: Path) -> tuple[TrainConfig, TaskConfig, dict]:
    """The TrainConfig and task saved in ``RUN/config.yaml``."""
    path = Path(run_dir) / "config.yaml"
    if not path.is_file():
        raise ConfigError(f"{run_dir}: not a run directory (no config.yaml); start one with `distnav train`")
    data = load_yaml(path)
    if not isinstance(data, dict) or "train" not in data or "task" not in data:
        raise ConfigError(f"{path}: not a distnav run config (expected 'train' and 'task')")
    cfg = from_dict(TrainConfig, data["train"], f"{path}: train")
    task = from_dict(TaskConfig, data["task"], f"{path}: task")
    return cfg, task, data


def prepare_resume(run_dir: str | Path, **budgets: Any) -> tuple[RunSetup, Checkpoint]:
    """Reload a run to continue it; ``budgets`` (max_frames, time_budget, episodes) replace the saved ones."""
    run_dir = Path(run_dir)
    cfg, task, _ = read_run_config(run_dir)
    new = {k: v for k, v in budgets.items() if v is not None}
    unknown = set(new) - {"max_frames", "time_budget", "episodes"}
    if unknown:
        raise ConfigError(f"resume: only the budgets can change, not {', '.join(sorted(unknown))}")
    cfg = dataclasses.replace(cfg, out=str(run_dir), **new)
    cfg.validate(f"{run_dir}/config.yaml: train")
    checkpoint = load_checkpoint(run_dir / "checkpoint.pt")
    heads = [A3C_HEAD] if cfg.regions == "none" else task.region_names
    if checkpoint.models.region_names != heads:
        raise ConfigError(f"{run_dir}: the checkpoint's regions {checkpoint.models.region_names} differ from config.yaml's {heads}")
    setup = RunSetup(cfg, task, run_dir, heads)
    setup.specs = _worker_specs(cfg, task, heads, 0.0)
    _check_world(setup)
    if checkpoint.task_hash != setup.task_hash:
        raise ConfigError(f"{run_dir}: the checkpoint belongs to another task or agent than config.yaml describes")
    reached = _budget_reached(cfg, checkpoint.counters, heads)
    if reached:
        raise ConfigError(f"{run_dir}: {reached} already; give a larger budget (--max-frames, --time-budget, --episodes)")
    return setup, checkpoint


def _budget_reached(cfg: TrainConfig, counters: dict, heads: list[str]) -> str | None:
    """Which budget the counters have used up, as words, or None."""
    if cfg.max_frames is not None and counters["frames"] >= cfg.max_frames:
        return f"the frame budget is reached ({counters['frames']:,} ≥ {cfg.max_frames:,} frames)"
    budget = cfg.time_budget_s
    if budget is not None and counters.get("elapsed_s", 0.0) >= budget:
        return f"the time budget is reached ({format_duration(counters['elapsed_s'])} ≥ {cfg.time_budget})"
    if cfg.episodes is not None and all(n >= cfg.episodes for n in counters["episodes"]):
        return f"every region has its {cfg.episodes} episodes"
    return None


def write_run_config(setup: RunSetup) -> None:
    cfg = setup.cfg
    data = {
        "distnav_version": __version__,
        "torch_version": str(torch.__version__),
        "python_version": sys.version.split()[0],
        "written": datetime.datetime.now().isoformat(timespec="seconds"),
        "method": cfg.method,
        "task_hash": setup.task_hash,
        "heads": setup.heads,
        "workers": [{"rank": s.rank, "region": s.head, "seed": s.seed} for s in setup.specs],
        "train": to_dict(cfg),
        "task": to_dict(setup.task),
    }
    text = yaml.safe_dump(data, sort_keys=False, allow_unicode=True)
    atomic_write(setup.run_dir / "config.yaml", lambda tmp: tmp.write_text(text))


# -------------------------------------------------------------------------------------------- the run's logs
class RunLog:
    """episodes.csv, TensorBoard and the rolling statistics of the progress line (main process only)."""

    def __init__(self, run_dir: Path, heads: list[str], tensorboard: bool, keep_rows: int | None = None):
        self.path = run_dir / "episodes.csv"
        if keep_rows is not None and self.path.is_file():
            self._truncate(keep_rows)
        new = not self.path.is_file()
        self.file = open(self.path, "a", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=EPISODE_FIELDS)
        if new:
            self.writer.writeheader()
        self.rows = keep_rows or 0
        self.episodes = {h: 0 for h in heads}
        self.recent = {h: collections.deque(maxlen=ROLLING) for h in heads}
        self.tb = None
        if tensorboard:
            try:
                from torch.utils.tensorboard import SummaryWriter

                self.tb = SummaryWriter(str(run_dir / "tensorboard"))
            except Exception:  # the optional tensorboard package is absent
                self.tb = None

    def _truncate(self, keep: int) -> None:
        """Drop rows written after the checkpoint being resumed (their training is not in it)."""
        with open(self.path, newline="") as f:
            rows = list(csv.DictReader(f))
        if len(rows) <= keep:
            return

        def write(tmp: Path) -> None:
            with open(tmp, "w", newline="") as out:
                w = csv.DictWriter(out, fieldnames=EPISODE_FIELDS)
                w.writeheader()
                w.writerows(rows[:keep])

        atomic_write(self.path, write)

    def episode(self, row: dict) -> None:
        self.writer.writerow(row)
        self.rows += 1
        head = row["region"]
        self.episodes[head] = max(self.episodes[head], row["episode"])
        self.recent[head].append(row["success"])
        if self.tb is not None:
            for key in ("length", "return", "success", "collisions"):
                self.tb.add_scalar(f"{head}/{key}", row[key], row["frames"])

    def update(self, stats: dict) -> None:
        if self.tb is not None:
            for key in ("loss", "policy_loss", "value_loss", "entropy", "aux_loss", "grad_norm"):
                self.tb.add_scalar(f"{stats['region']}/train/{key}", stats[key], stats["frames"])

    def success(self) -> dict[str, float]:
        return {h: sum(r) / len(r) for h, r in self.recent.items() if r}

    def flush(self) -> None:
        self.file.flush()
        if self.tb is not None:
            self.tb.flush()

    def close(self) -> None:
        self.file.close()
        if self.tb is not None:
            self.tb.close()


# -------------------------------------------------------------------------------------------- running it
def train(cfg: TrainConfig, agent_overrides: dict | None = None, force: bool = False,
          echo: Callable[[str], None] | None = None) -> TrainResult:
    """Train a new run (see the module docstring). Raises ConfigError before spawning when it cannot start."""
    setup = prepare(cfg, agent_overrides, force)
    write_run_config(setup)
    return run(setup, None, echo)


def resume(run_dir: str | Path, echo: Callable[[str], None] | None = None, **budgets: Any) -> TrainResult:
    """Continue a run from its last checkpoint, counters preserved, with optionally larger budgets."""
    setup, checkpoint = prepare_resume(run_dir, **budgets)
    write_run_config(setup)
    return run(setup, checkpoint, echo)


def run(setup: RunSetup, checkpoint: Checkpoint | None, echo: Callable[[str], None] | None = None) -> TrainResult:
    """Build the shared model and optimizer, spawn the workers and watch them until the run stops."""
    echo = echo or (lambda text: print(text, file=sys.stderr, flush=True))
    cfg, run_dir, heads = setup.cfg, setup.run_dir, setup.heads
    from distnav.env import load_world

    load_world(setup.task).ensure_cache(cfg.backend, progress=True)  # rendered once, before any worker starts

    # The one copy of every parameter and of the optimizer's state, in shared memory.
    torch.manual_seed(cfg.seed)  # the initial weights follow the base seed too
    shared = RegionModels(cfg.model, heads)
    if checkpoint is not None:
        shared.load_state_dict(checkpoint.models.state_dict())
    shared.share_memory()
    optimizer = make_optimizer(cfg.optimizer, shared.parameters(), cfg.lr, cfg.optimizer_eps)
    if checkpoint is not None and checkpoint.optimizer is not None:
        optimizer.load_state_dict(checkpoint.optimizer)
    optimizer.share_memory()

    before = checkpoint.counters if checkpoint is not None else {}
    elapsed_before = float(before.get("elapsed_s", 0.0))
    ctx = mp.get_context("spawn")
    counters = SharedCounters(ctx, len(heads), len(setup.specs), before or None)
    log = RunLog(run_dir, heads, cfg.tensorboard, keep_rows=before.get("episodes_logged") if before else None)
    for head, n in zip(heads, counters.snapshot()["episodes"]):
        log.episodes[head] = n
    # One queue per worker: a worker killed in the middle of a message leaves only its own queue unreadable.
    channels, stop = [ctx.Queue() for _ in setup.specs], ctx.Event()
    session_start = time.time()
    start_time = session_start - elapsed_before
    specs = [dataclasses.replace(s, start_time=start_time) for s in setup.specs]

    def elapsed() -> float:
        return time.time() - start_time

    def save(status: str) -> Path:
        state = {**counters.snapshot(), "elapsed_s": elapsed(), "episodes_logged": log.rows}
        log.flush()
        latest = run_dir / "checkpoint.pt"
        args = (shared, optimizer, state, setup.task, setup.task_hash, to_dict(cfg), status)
        if status == "periodic" and cfg.keep_checkpoints > 0:
            history = run_dir / "checkpoints" / f"frames-{state['frames']:012d}.pt"
            save_checkpoint(history, *args)
            atomic_write(latest, lambda tmp: shutil.copyfile(history, tmp))
            for old in sorted((run_dir / "checkpoints").glob("frames-*.pt"))[: -cfg.keep_checkpoints]:
                old.unlink(missing_ok=True)
        else:
            save_checkpoint(latest, *args)
        return latest

    status, reason, failure = "budget", "", None
    last_checkpoint = last_progress = time.time()
    frames_at_progress = counters.frames.value
    budget_s = cfg.time_budget_s
    processes: list = []
    # Ctrl-C only raises a flag the loop reads: an exception at a random point could cut a message
    # off half-read from the queue (and then hang the reads that follow).
    interrupted = threading.Event()
    in_main_thread = threading.current_thread() is threading.main_thread()
    if in_main_thread:  # SIGTERM (kill, a job scheduler's stop) is handled like Ctrl-C
        previous_handler = signal.signal(signal.SIGINT, lambda signum, frame: interrupted.set())
        previous_term = signal.signal(signal.SIGTERM, lambda signum, frame: interrupted.set())
    try:
        _spawn(ctx, specs, shared, optimizer, counters, channels, stop, processes)
        echo(f"training {cfg.method}: {len(heads)} model(s) {', '.join(heads)}; {len(specs)} workers × "
             f"{cfg.envs_per_worker} envs at {cfg.model.resolution}²; run directory {run_dir}")
        if cfg.tensorboard and log.tb is None:
            echo("note: no TensorBoard event files (install the 'tensorboard' package, or pass --no-tensorboard)")
        while True:
            if interrupted.is_set():
                status, reason = "interrupted", "stopped by Ctrl-C"
                break
            time.sleep(0.1)
            failure = _handle_messages(processes, channels, log, specs) or failure
            failure = failure or _dead_worker(processes, specs)
            if failure:
                status, reason = "failed", failure.splitlines()[0]
                break
            if all(p.exitcode is not None for p in processes):
                reason = _budget_reached(cfg, {**counters.snapshot(), "elapsed_s": elapsed()}, heads) or "workers done"
                break
            now = time.time()
            if budget_s is not None and elapsed() >= budget_s and not stop.is_set():
                stop.set()
            if now - last_checkpoint >= cfg.checkpoint_interval:
                save("periodic")
                last_checkpoint = now
            if now - last_progress >= cfg.progress_interval:
                frames = counters.frames.value
                echo(_progress_line(elapsed(), frames, (frames - frames_at_progress) / (now - last_progress),
                                    log, cfg, heads))
                last_progress, frames_at_progress = now, frames
                log.flush()
    except KeyboardInterrupt:
        status, reason = "interrupted", "stopped by Ctrl-C"
    except BaseException:
        status = "failed"  # the trainer itself: the workers are stopped and the state saved, then it propagates
        raise
    finally:
        stop.set()  # a second Ctrl-C only raises the flag again: it cannot cut the final checkpoint short
        late_failure = _shutdown(processes, channels, log, specs)
        if late_failure and status == "budget":
            failure = late_failure
            status, reason = "failed", late_failure.splitlines()[0]
        latest = save(status)
        log.close()
        if in_main_thread:
            signal.signal(signal.SIGINT, previous_handler)
            signal.signal(signal.SIGTERM, previous_term)
    result = TrainResult(run_dir, status, reason, int(counters.frames.value), elapsed(),
                         dict(zip(heads, counters.snapshot()["episodes"])), log.success(), latest)
    if status == "failed":
        raise WorkerFailed(f"{failure}\nthe run stopped; the last state is saved in {latest}")
    return result


def _spawn(ctx, specs, shared, optimizer, counters, channels, stop, processes: list) -> None:
    """Start the workers (appended to ``processes``) with Ctrl-C ignored (inherited by the children) and one thread each."""
    restore = None
    if threading.current_thread() is threading.main_thread():
        restore = signal.signal(signal.SIGINT, signal.SIG_IGN)
    threads = os.environ.get("OMP_NUM_THREADS")
    os.environ["OMP_NUM_THREADS"] = "1"
    try:
        for spec, channel in zip(specs, channels):
            p = ctx.Process(target=run_worker, args=(spec, shared, optimizer, counters, channel, stop),
                            name=f"distnav-worker-{spec.rank}", daemon=True)
            p.start()
            processes.append(p)
    finally:
        if threads is None:
            os.environ.pop("OMP_NUM_THREADS", None)
        else:
            os.environ["OMP_NUM_THREADS"] = threads
        if restore is not None:
            signal.signal(signal.SIGINT, restore)


def _handle_messages(processes, channels, log: RunLog, specs) -> str | None:
    """Log every message waiting in the workers' queues; → the first failure reported, if any.

    A worker killed by a signal may have died half-way through writing a message, so its queue is
    no longer read (a worker that raised exits normally, after its report is fully written).
    """
    failure = None
    for p, channel in zip(processes, channels):
        if p.exitcode is not None and p.exitcode < 0:
            continue
        while True:
            try:
                item = channel.get_nowait()
            except queue.Empty:
                break
            kind = item[0]
            if kind == "episode":
                log.episode(item[1])
            elif kind == "update":
                log.update(item[1])
            elif kind == "error" and failure is None:
                rank, message, trace = item[1], item[2], item[3]
                failure = f"worker {rank} (region {specs[rank].head}) failed: {message}\n{trace.rstrip()}"
    return failure


def _dead_worker(processes, specs) -> str | None:
    """A worker that exited with an error status without reporting (killed, or died in start-up)."""
    for p, spec in zip(processes, specs):
        if p.exitcode not in (None, 0):
            how = f"was killed by signal {-p.exitcode}" if p.exitcode < 0 else f"exited with status {p.exitcode}"
            return f"worker {spec.rank} (region {spec.head}) {how}"
    return None


def _shutdown(processes, channels, log, specs, grace: float = 15.0) -> str | None:
    """Let the workers finish their update and exit (reading their last messages); end stragglers."""
    failure = None
    deadline = time.time() + grace
    while any(p.is_alive() for p in processes) and time.time() < deadline:
        failure = _handle_messages(processes, channels, log, specs) or failure
        time.sleep(0.05)
    for p in processes:
        if p.is_alive():
            p.terminate()
        p.join(timeout=5)
    return _handle_messages(processes, channels, log, specs) or failure


def _progress_line(elapsed: float, frames: int, fps: float, log: RunLog, cfg: TrainConfig, heads: list[str]) -> str:
    success = log.success()
    parts = [f"[{format_duration(elapsed)}] {frames:,} frames {fps:,.0f} f/s"]
    for head in heads:
        rate = success.get(head)
        parts.append(f"{head} {log.episodes[head]} ep {'-' if rate is None else f'{100 * rate:.0f}%'}")
    left = []
    if cfg.time_budget_s is not None:
        left.append(cfg.time_budget_s - elapsed)
    if cfg.max_frames is not None and fps > 0:
        left.append((cfg.max_frames - frames) / fps)
    if cfg.episodes is not None and elapsed > 0:
        rates = [log.episodes[h] / elapsed for h in heads]
        if all(r > 0 for r in rates):
            left.append(max((cfg.episodes - log.episodes[h]) / r for h, r in zip(heads, rates)))
    parts.append(f"left ~{format_duration(min(left))}" if left else "left ?")
    return " | ".join(parts)
