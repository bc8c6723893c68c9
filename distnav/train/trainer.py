"""The Hogwild A3C trainer: checks everything, spawns the workers, watches them, writes the run directory.

``train(cfg)`` (and ``resume(run_dir)``) do, in the main process:

1. resolve the task, the regions and the run directory, and check them — a run that cannot start
   fails here, before anything is spawned, with one :class:`ConfigError` line (:func:`prepare`);
2. build the observation cache, then the shared model (encoder, decoder, one head per region) and
   the shared optimizer, in shared memory (:func:`shared_model`);
3. start ``workers_per_region`` worker processes per region, or ``workers`` in all (distnav.train.worker), forked
   by a server that imported torch once (distnav.train.forkserver);
4. watch: episodes.csv and TensorBoard from the workers' messages, a progress line, checkpoints
   (the first after a minute, then every ``checkpoint_interval``), the time budget, dead workers;
   stop cleanly at the first budget reached, on Ctrl-C, or when a worker fails (its traceback is
   printed and :class:`WorkerFailed` raised). Every way out writes a final checkpoint.

The run directory and its files are described, read and written by :mod:`distnav.runs`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import os
import queue
import shutil
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import torch
import torch.distributed as dist

from distnav.config import AUTO_REGIONS, TaskConfig, load_regions_file, load_task, with_auto_regions
from distnav.env import NavEnv, load_world
from distnav.errors import ConfigError, DistnavError
from distnav.io import atomic_write
from distnav.model import RegionModels
from distnav.runs import (CHECKPOINT_NAME, CHECKPOINTS_DIR, CONFIG_NAME, TRAINING_FILES, Checkpoint, load_checkpoint,
                          read_run_config, run_dir_of, save_checkpoint, task_hash, this_machine, write_run_config)
from distnav.train.config import A3C_HEAD, TrainConfig, check_resume_options, format_duration
from distnav.train.distributed import RankInfo, RankSync, deal_workers, init_process_group
from distnav.train.precision_probe import training_precision
from distnav.train.runlog import COLLAPSED, HEALTH_UPDATES, ROLLING, RunLog
from distnav.train.shared_optim import SharedOptimizer, make_optimizer
from distnav.train.worker import SharedCounters, WorkerSpec, run_worker, served_regions, worker_context

FIRST_CHECKPOINT_S = 60.0
"""The first periodic checkpoint comes this soon (or at ``checkpoint_interval`` if shorter): a run killed
in its first minutes can still be resumed."""
COLLAPSE_WARNING = ("warning: the shared encoder has collapsed: in each of the last {updates} updates fewer than "
                    "{share:.0%} of its embedding dimensions varied across the views (its last ReLUs are dead), so the "
                    "heads see no image and will not learn from it; train again with a lower --lr (now {lr:g}) or "
                    "--max-grad-norm (now {clip:g})")
"""Printed once a run when :meth:`RunLog.encoder_collapsed` (TensorBoard: <region>/train/live_dims)."""

Echo = Callable[[str], None]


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
    precision_note: str = "as saved"
    """Why the run trains in its precision (printed when it starts)."""
    rank: RankInfo | None = None
    """Several machines (torchrun): this process's rank; None: one machine."""
    shares: list[list[WorkerSpec]] | None = None
    """Several machines: each rank's workers (distributed.deal_workers), numbered over the whole run."""
    machines: list[dict] = field(default_factory=list)
    """The machines earlier sessions of a resumed run trained on (config.yaml's ``machines``; rank 0's on several)."""

    @property
    def local_specs(self) -> list[WorkerSpec]:
        """The workers this process spawns."""
        return self.specs if self.shares is None else self.shares[self.rank.rank]

    @property
    def total_workers(self) -> int:
        return len(self.specs) if self.shares is None else sum(len(share) for share in self.shares)


# -------------------------------------------------------------------------------------------- 1. preparing a run
def _check_run_dir(run_dir: Path, force: bool) -> None:
    existing = [name for name in TRAINING_FILES if (run_dir / name).exists()]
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


def _heads(cfg: TrainConfig, world) -> list[str]:
    """The models a run trains: one per region in play (every region; a shortened route: its regions), or
    the baseline's single one."""
    return [A3C_HEAD] if cfg.regions == "none" else [world.region_names[k] for k in world.play_regions]


def _worker_specs(cfg: TrainConfig, task: TaskConfig, heads: list[str], regions: int) -> list[WorkerSpec]:
    """The run's workers: ``workers`` in all, or ``workers_per_region`` per region in play (``regions`` of them);
    the baseline runs the same number over the whole task. With fewer workers than regions, worker k serves
    regions k, k + W, k + 2W, … in turn."""
    total = cfg.workers if cfg.workers is not None else cfg.workers_per_region * regions
    specs = []
    for rank in range(total):
        serves: tuple[int, ...] = ()
        if cfg.regions == "none":
            head, region = A3C_HEAD, None
        else:
            if cfg.workers is None:
                index = rank // cfg.workers_per_region
            else:
                index = rank % len(heads)
                serves = served_regions(rank, total, len(heads))
            head = region = heads[index]
        specs.append(WorkerSpec(rank, head, heads.index(head), region, task, cfg, 0.0, serves))
    return specs


def _setup(cfg: TrainConfig, task: TaskConfig, run_dir: Path) -> RunSetup:
    """The run's workers, and its world checked: one env per region opened without rendering, so bad
    scenes or regions fail here."""
    world = load_world(task)
    heads = _heads(cfg, world)
    setup = RunSetup(cfg, task, run_dir, heads, _worker_specs(cfg, task, heads, len(world.play_regions)))
    setup.task_hash = task_hash(world)
    regions = {None} if cfg.regions == "none" else {heads[h] for spec in setup.specs for h in spec.homes}
    for region in sorted(regions, key=str):
        NavEnv(setup.task, region=region, cache=False, world=world, **cfg.env_options()).close()
    return setup


def prepare(cfg: TrainConfig, agent_overrides: dict | None = None, force: bool = False) -> RunSetup:
    """Resolve and check a new run: task, regions, world, run directory. Nothing is spawned."""
    cfg.validate("train")
    task = load_task(cfg.task, **(agent_overrides or {}))
    if task.source:  # saved in config.yaml: resume, build-db and evaluate may run from another folder
        task = dataclasses.replace(task, source=str(Path(task.source).resolve()))
    if cfg.regions == AUTO_REGIONS:
        task = with_auto_regions(task)
    elif cfg.regions not in ("task", "none"):
        task = load_regions_file(cfg.regions, task)
    if task.auto_regions:  # found from the geometry once, here: config.yaml keeps them for build-db, evaluate, resume
        task = load_world(task).task
    if cfg.route_regions is not None:
        task = dataclasses.replace(task, route_regions=cfg.route_regions)
    run_dir = run_dir_of(cfg, task)
    resolved = dataclasses.replace(
        cfg.with_default_budget(),
        out=str(run_dir),
        eps=cfg.optimizer_eps,
        model=dataclasses.replace(cfg.model, resolution=task.agent.resolution),
    )
    precision, why = training_precision(resolved)  # probed at the task's resolution
    resolved = dataclasses.replace(resolved, precision=precision)
    resolved.validate("train")
    setup = _setup(resolved, task, run_dir)
    setup.precision_note = why
    _check_run_dir(run_dir, force)
    return setup


def prepare_resume(run_dir: str | Path, given: dict | None = None) -> tuple[RunSetup, Checkpoint]:
    """Reload a run to continue it. ``given``: the options the user gave; only the budgets (max_frames,
    time_budget, episodes) may be among them, and they replace the saved ones."""
    run_dir = Path(run_dir)
    check_resume_options(given or {})
    cfg, task, saved = read_run_config(run_dir)
    budgets = {k: v for k, v in (given or {}).items() if v is not None}
    cfg = dataclasses.replace(cfg, out=str(run_dir), **budgets)
    cfg.validate(f"{run_dir / CONFIG_NAME}: train")
    if not (run_dir / CHECKPOINT_NAME).is_file():
        raise ConfigError(
            f"{run_dir}: no {CHECKPOINT_NAME} to resume from (the run stopped before its first checkpoint, "
            f"{format_duration(FIRST_CHECKPOINT_S)} in); start it again with `distnav train ... --out {run_dir} --force`"
        )
    checkpoint = load_checkpoint(run_dir / CHECKPOINT_NAME)
    setup = _setup(cfg, task, run_dir)
    setup.machines = list(saved.get("machines") or [])
    if checkpoint.models.region_names != setup.heads:
        raise ConfigError(f"{run_dir}: the checkpoint's regions {checkpoint.models.region_names} differ from "
                          f"{CONFIG_NAME}'s {setup.heads}")
    if checkpoint.task_hash != setup.task_hash:
        raise ConfigError(f"{run_dir}: the checkpoint belongs to another task or agent than {CONFIG_NAME} describes")
    reached = budget_reached(cfg, checkpoint.counters, setup.heads)
    if reached:
        raise ConfigError(f"{run_dir}: {reached} already; give a larger budget (--max-frames, --time-budget, --episodes)")
    return setup, checkpoint


def budget_reached(cfg: TrainConfig, counters: dict, heads: list[str]) -> str | None:
    """Which budget the counters have used up, as words, or None."""
    if cfg.max_frames is not None and counters["frames"] >= cfg.max_frames:
        return f"the frame budget is reached ({counters['frames']:,} ≥ {cfg.max_frames:,} frames)"
    budget = cfg.time_budget_s
    if budget is not None and counters.get("elapsed_s", 0.0) >= budget:
        return f"the time budget is reached ({format_duration(counters['elapsed_s'])} ≥ {cfg.time_budget})"
    if cfg.episodes is not None and all(n >= cfg.episodes for n in counters["episodes"]):
        return f"every region has its {cfg.episodes} episodes"
    return None


def _write_config(setup: RunSetup) -> None:
    shares = setup.shares if setup.shares is not None else [setup.specs]
    workers = [{"rank": s.rank, "region": s.head, "seed": s.seed,
                **({"serves": [setup.heads[h] for h in s.serves]} if s.serves else {}),
                **({"on_rank": r} if setup.shares is not None else {})}
               for r, share in enumerate(shares) for s in share]
    here = this_machine()
    machines = setup.machines + ([here] if not setup.machines or setup.machines[-1] != here else [])
    write_run_config(setup.run_dir, setup.cfg, setup.task, setup.task_hash, setup.heads, workers, machines)


# -------------------------------------------------------------------------------------------- the entry points
def train(cfg: TrainConfig, agent_overrides: dict | None = None, force: bool = False,
          echo: Echo | None = None) -> TrainResult:
    """Train a new run (see the module docstring). Raises ConfigError before spawning when it cannot start."""
    setup = prepare(cfg, agent_overrides, force)
    _write_config(setup)
    return run(setup, None, echo)


def resume(run_dir: str | Path, echo: Echo | None = None, **given) -> TrainResult:
    """Continue a run from its last checkpoint, counters preserved; ``given`` may hold larger budgets
    (:data:`~distnav.train.config.BUDGETS`) and nothing else."""
    setup, checkpoint = prepare_resume(run_dir, given)
    _write_config(setup)
    return run(setup, checkpoint, echo)


def run_ranked(info: RankInfo, start: Callable[[], tuple[RunSetup, Checkpoint | None]],
               echo: Echo | None = None) -> TrainResult:
    """One rank of a run on several machines (launched by torchrun; distnav.train.distributed). Rank 0 prepares
    the run (``start``: :func:`prepare` or :func:`prepare_resume`), owns its directory and hands the setup and
    the state to resume from to every rank; each rank then trains its share of the workers."""
    init_process_group(info)
    try:
        payload: list = [None]
        if info.is_main:
            try:
                payload = [start() + (None,)]
            except DistnavError as err:  # every rank reports it and exits with status 2
                payload = [(None, None, err)]
        dist.broadcast_object_list(payload, src=0)
        setup, checkpoint, error = payload[0]
        if error is not None:
            raise error
        if setup.cfg.rebalance is not None:
            raise ConfigError("train: --rebalance works on one machine only (each rank would need every region's "
                              "rolling success)")
        shares = deal_workers(setup.specs, len(setup.heads), info.world_size, by_head=setup.cfg.regions != "none")
        setup = dataclasses.replace(setup, rank=info, shares=shares)
        if info.is_main:
            _write_config(setup)
        return run(setup, checkpoint, echo)
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()


def run(setup: RunSetup, checkpoint: Checkpoint | None, echo: Echo | None = None) -> TrainResult:
    """Steps 2–4 of the module docstring for a prepared run (``checkpoint``: the state to resume from)."""
    echo = echo or (lambda text: print(text, file=sys.stderr, flush=True))
    load_world(setup.task).ensure_cache(setup.cfg.backend, progress=True)  # rendered once, before any worker starts
    shared, optimizer = shared_model(setup.cfg, setup.heads, checkpoint)
    session = _Session(setup, shared, optimizer, checkpoint, echo)
    with _stop_requests() as interrupted:
        session.spawn()
        session.watch(interrupted)
    return session.result()


# -------------------------------------------------------------------------------------------- 2. the shared model
def shared_model(cfg: TrainConfig, heads: list[str], checkpoint: Checkpoint | None = None
                 ) -> tuple[RegionModels, SharedOptimizer]:
    """The one copy of every parameter and of the optimizer's state, in shared memory (from ``checkpoint``
    when resuming; otherwise initial weights drawn from the run's base seed)."""
    torch.manual_seed(cfg.seed)
    shared = RegionModels(cfg.model, heads)
    if checkpoint is not None:
        shared.load_state_dict(checkpoint.models.state_dict())
    shared.share_memory()
    optimizer = make_optimizer(cfg.optimizer, shared.parameters(), cfg.lr, cfg.optimizer_eps)
    if checkpoint is not None and checkpoint.optimizer is not None:
        optimizer.load_state_dict(checkpoint.optimizer)
    optimizer.share_memory()
    return shared, optimizer


# -------------------------------------------------------------------------------------------- 3–4. spawn and watch
@contextlib.contextmanager
def _stop_requests() -> Iterator[threading.Event]:
    """An event set by Ctrl-C or SIGTERM (kill, a job scheduler's stop) while the block runs.

    Ctrl-C only raises a flag the watch loop reads: an exception at a random point could cut a message
    off half-read from a queue (and then hang the reads that follow)."""
    interrupted = threading.Event()
    if threading.current_thread() is not threading.main_thread():
        yield interrupted
        return
    previous = {sig: signal.signal(sig, lambda signum, frame: interrupted.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield interrupted
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


class _Session:
    """One training session of a run: its workers, their channels, the log and the checkpoints."""

    def __init__(self, setup: RunSetup, shared: RegionModels, optimizer: SharedOptimizer,
                 checkpoint: Checkpoint | None, echo: Echo):
        self.setup, self.cfg, self.shared, self.optimizer, self.echo = setup, setup.cfg, shared, optimizer, echo
        before = checkpoint.counters if checkpoint is not None else {}
        self.ctx = worker_context()
        self.counters = SharedCounters(self.ctx, len(setup.heads), setup.total_workers, before or None)
        self.main = setup.rank is None or setup.rank.is_main  # writes the run directory and the progress line
        self.log = RunLog(setup.run_dir if self.main else None, setup.heads, self.cfg.tensorboard and self.main,
                          keep_rows=before.get("episodes_logged") if before else None,
                          rank=setup.rank.rank if setup.rank else 0)
        for head, n in zip(setup.heads, self.counters.snapshot()["episodes"]):
            self.log.episodes[head] = n
        # One queue per worker: a worker killed in the middle of a message leaves only its own queue unreadable.
        self.channels = [self.ctx.Queue() for _ in setup.local_specs]
        self.stop = self.ctx.Event()
        # The shared model and optimizer reach each worker through a queue of its own, not its start arguments:
        # those carry at most ~250 file descriptors to a forked worker, one per shared tensor (Task 3 has ~700).
        # A worker that dies before reading its queue must not keep the trainer from exiting (cancel_join_thread).
        self.handoffs = [self.ctx.Queue() for _ in setup.local_specs]
        for handoff in self.handoffs:
            handoff.cancel_join_thread()
        self.start_time = time.time() - float(before.get("elapsed_s", 0.0))
        self.specs = [dataclasses.replace(s, start_time=self.start_time) for s in setup.local_specs]
        self.processes: list = []
        self.status, self.reason, self.failure = "budget", "", None
        self.collapse_warned = False
        self.latest = setup.run_dir / CHECKPOINT_NAME
        self.sync = None if setup.rank is None else RankSync(
            setup.rank, shared, {s.head_index for s in self.specs}, self.counters, self.log, self.cfg.sync_mode)

    def elapsed(self) -> float:
        return time.time() - self.start_time

    # ---- the steps
    def spawn(self) -> None:
        """Start the workers, one thread each, and hand each the shared model. Ctrl-C and OMP_NUM_THREADS=1 hold
        meanwhile: the fork server, started with the first worker, inherits both (each worker then sets its own)."""
        restore = None
        if threading.current_thread() is threading.main_thread():
            restore = signal.signal(signal.SIGINT, signal.SIG_IGN)
        threads = os.environ.get("OMP_NUM_THREADS")
        os.environ["OMP_NUM_THREADS"] = "1"
        try:
            for spec, channel, handoff in zip(self.specs, self.channels, self.handoffs):
                p = self.ctx.Process(
                    target=run_worker, args=(spec, handoff, self.counters, channel, self.stop, dict(os.environ)),
                    name=f"distnav-worker-{spec.rank}", daemon=True)
                p.start()
                handoff.put((self.shared, self.optimizer))
                self.processes.append(p)
        finally:
            if threads is None:
                os.environ.pop("OMP_NUM_THREADS", None)
            else:
                os.environ["OMP_NUM_THREADS"] = threads
            if restore is not None:
                signal.signal(signal.SIGINT, restore)
        cfg, heads = self.cfg, self.setup.heads
        if not self.main:
            return
        self.echo(f"training {cfg.method} ({cfg.profile} profile): {len(heads)} model(s) {', '.join(heads)}; "
                  f"{self.setup.total_workers} workers × {cfg.envs_per_worker} envs at {cfg.model.resolution}², "
                  f"{cfg.precision} ({self.setup.precision_note}); run directory {self.setup.run_dir}")
        if self.setup.shares is not None:
            self.echo(f"{len(self.setup.shares)} ranks, parameters synchronised ({cfg.sync_mode}) every "
                      f"{cfg.sync_interval:g} s ({self.sync.params.bytes / 2**20:.1f} MiB): " + "; ".join(
                          f"rank {r}: " + ", ".join(sorted({s.head for s in share}, key=heads.index))
                          for r, share in enumerate(self.setup.shares)))
        if cfg.tensorboard and self.log.tb is None:
            self.echo("note: no TensorBoard event files (install the 'tensorboard' package, or pass --no-tensorboard)")

    def watch(self, interrupted: threading.Event) -> None:
        """Log, report progress and checkpoint until a budget, Ctrl-C or a failure stops the run; then stop the
        workers and write the final checkpoint (whatever ended the loop)."""
        try:
            self._loop(interrupted)
        except KeyboardInterrupt:
            self.status, self.reason = "interrupted", "stopped by Ctrl-C"
        except BaseException:
            self.status = "failed"  # the trainer itself: the workers are stopped and the state saved, then it propagates
            raise
        finally:
            self.stop.set()  # a second Ctrl-C only raises the flag again: it cannot cut the final checkpoint short
            late_failure = self._shutdown()
            if late_failure and self.status == "budget":
                self.failure = late_failure
                self.status, self.reason = "failed", late_failure.splitlines()[0]
            if self.sync is not None and self.sync.connected:
                self._exchange((self.status, self.reason), final=True)  # the last updates, counters, episodes
                if self.sync.connected:
                    self.echo(f"rank {self.setup.rank.rank}: {self.sync.count} synchronisations, "
                              f"{1000 * self.sync.seconds / max(self.sync.count, 1):.0f} ms each; parameters after "
                              f"the last: {self.sync.digest()}")
            if self.sync is not None:
                self.sync.close()
            self.latest = self.save(self.status)
            self.log.close()

    def result(self) -> TrainResult:
        counters = self.counters.snapshot()
        result = TrainResult(self.setup.run_dir, self.status, self.reason, int(counters["frames"]), self.elapsed(),
                             dict(zip(self.setup.heads, counters["episodes"])), self.log.success(), self.latest)
        if self.status == "failed":
            raise WorkerFailed(f"{self.failure}\nthe run stopped; the last state is saved in {self.latest}")
        return result

    # ---- inside the watch loop
    def _loop(self, interrupted: threading.Event) -> None:
        cfg = self.cfg
        next_checkpoint = time.time() + min(FIRST_CHECKPOINT_S, cfg.checkpoint_interval)
        next_sync = time.time() + cfg.sync_interval
        last_progress, frames_at_progress = time.time(), self.counters.frames.value
        while True:
            ended = self._ended(interrupted)
            if self.sync is not None and (ended or time.time() >= next_sync):
                # Several machines: each stop is decided together, at a synchronisation.
                ended = self._exchange(ended)
                next_sync = time.time() + cfg.sync_interval
            if ended:
                self.status, self.reason = ended
                return
            now = time.time()
            if cfg.time_budget_s is not None and self.elapsed() >= cfg.time_budget_s:
                self.stop.set()
            if now >= next_checkpoint:
                self.save("periodic")
                next_checkpoint = now + cfg.checkpoint_interval
            if self.main and now - last_progress >= cfg.progress_interval:
                frames = self.counters.frames.value
                fps = (frames - frames_at_progress) / (now - last_progress)
                serving = cfg.rebalance is not None or any(s.serves for s in self.specs)
                training = list(self.counters.training) if serving else None
                self.echo(_progress_line(self.elapsed(), frames, fps, self.log, cfg, self.setup.heads, training))
                last_progress, frames_at_progress = now, frames
                self.log.flush()
            if self.main and not self.collapse_warned and self.log.encoder_collapsed():
                self.collapse_warned = True
                self.echo(COLLAPSE_WARNING.format(updates=HEALTH_UPDATES, share=COLLAPSED, lr=cfg.lr,
                                                  clip=cfg.max_grad_norm))

    def _ended(self, interrupted: threading.Event) -> tuple[str, str] | None:
        """(status, reason) when this process's part of the run is over: Ctrl-C, a failure, every worker done."""
        if interrupted.is_set():
            return "interrupted", "stopped by Ctrl-C"
        time.sleep(0.1)
        self.failure = self._handle_messages() or self.failure or _dead_worker(self.processes, self.specs)
        if self.cfg.rebalance is not None:
            self._publish_rolling_success()
        if self.failure:
            return "failed", self.failure.splitlines()[0]
        if all(p.exitcode is not None for p in self.processes):
            state = {**self.counters.snapshot(), "elapsed_s": self.elapsed()}
            return "budget", budget_reached(self.cfg, state, self.setup.heads) or "workers done"
        return None

    def _exchange(self, ended: tuple[str, str] | None = None, final: bool = False) -> tuple[str, str] | None:
        """Several machines: synchronise with the other ranks (RankSync.exchange); → how the run ends, if it does.
        A rank that does not answer ends the run as failed, naming it."""
        try:
            ended = self.sync.exchange(ended, final)
        except RuntimeError as err:  # a collective timed out or a peer's connection closed
            self.failure = self.sync.lost(err)
            ended = "failed", self.failure
        if ended is not None and ended[0] == "failed":
            self.failure = self.failure or ended[1]  # another rank's failure is this rank's too
            if final:
                self.status, self.reason = ended
        return ended

    def _publish_rolling_success(self) -> None:
        """Rebalancing: hand the workers each head's rolling success, as the progress line shows it."""
        for k, head in enumerate(self.setup.heads):
            recent = self.log.recent[head]
            self.counters.rolling_n[k] = len(recent)
            self.counters.rolling[k] = sum(recent) / len(recent) if recent else 0.0

    def save(self, status: str) -> Path:
        """Write RUN/checkpoint.pt (a periodic one also into RUN/checkpoints/, keeping the last few)."""
        run_dir, cfg = self.setup.run_dir, self.cfg
        if not self.main:
            return self.latest
        state = {**self.counters.snapshot(), "elapsed_s": self.elapsed(), "episodes_logged": self.log.rows}
        self.log.flush()
        latest = run_dir / CHECKPOINT_NAME
        args = (self.shared, self.optimizer, state, self.setup.task, self.setup.task_hash, cfg, status)
        if status == "periodic" and cfg.keep_checkpoints > 0:
            history = run_dir / CHECKPOINTS_DIR / f"frames-{state['frames']:012d}.pt"
            save_checkpoint(history, *args)
            atomic_write(latest, lambda tmp: shutil.copyfile(history, tmp))
            for old in sorted((run_dir / CHECKPOINTS_DIR).glob("frames-*.pt"))[: -cfg.keep_checkpoints]:
                old.unlink(missing_ok=True)
        else:
            save_checkpoint(latest, *args)
        return latest

    def _handle_messages(self) -> str | None:
        return handle_messages(self.processes, self.channels, self.log, self.specs)

    def _shutdown(self, grace: float = 15.0) -> str | None:
        """Let the workers finish their update and exit (reading their last messages); end stragglers."""
        failure = None
        deadline = time.time() + grace
        while any(p.is_alive() for p in self.processes) and time.time() < deadline:
            failure = self._handle_messages() or failure
            time.sleep(0.05)
        for p in self.processes:
            if p.is_alive():
                p.terminate()
            p.join(timeout=5)
        return self._handle_messages() or failure


def handle_messages(processes, channels, log: RunLog, specs: list[WorkerSpec]) -> str | None:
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
                head = next(s.head for s in specs if s.rank == rank)
                failure = f"worker {rank} (region {head}) failed: {message}\n{trace.rstrip()}"
    return failure


def _dead_worker(processes, specs) -> str | None:
    """A worker that exited with an error status without reporting (killed, or died in start-up)."""
    for p, spec in zip(processes, specs):
        if p.exitcode not in (None, 0):
            how = f"was killed by signal {-p.exitcode}" if p.exitcode < 0 else f"exited with status {p.exitcode}"
            return f"worker {spec.rank} (region {spec.head}) {how}"
    return None


def _progress_line(elapsed: float, frames: int, fps: float, log: RunLog, cfg: TrainConfig, heads: list[str],
                   training: list[int] | None = None) -> str:
    """One progress line; ``training`` (rebalancing, workers serving several regions): the head each worker
    trains now, shown as ×workers."""
    success = log.success()
    parts = [f"[{format_duration(elapsed)}] {frames:,} frames {fps:,.0f} f/s"]
    for k, head in enumerate(heads):
        rate = success.get(head)
        workers = f" ×{training.count(k)}" if training is not None else ""
        parts.append(f"{head} {log.episodes[head]} ep {'-' if rate is None else f'{100 * rate:.0f}%'}{workers}")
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
