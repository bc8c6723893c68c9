"""The Hogwild A3C trainer: checks everything, spawns the workers, watches them, writes the run directory.

``train(cfg)`` (and ``resume(run_dir)``) do, in the main process:

1. resolve the task, the regions and the run directory, and check them — a run that cannot start
   fails here, before anything is spawned, with one :class:`ConfigError` line; the cheap checks (the
   options, the run directory) come before the costly ones (the precision probe, the world) (:func:`prepare`);
2. build the observation cache, then the shared model (encoder, decoder, one head per region) and
   the shared optimizer, in shared memory (:func:`shared_model`);
3. start ``workers_per_region`` worker processes per region, or ``workers`` in all (distnav.train.worker), forked
   by a server that imported torch once (distnav.train.supervisor, distnav.train.forkserver);
4. watch (:class:`_Session`): episodes.csv and TensorBoard from the workers' messages, the progress line
   (distnav.train.progress), the rebalancing signals, the synchronisation of the ranks (distnav.train.distributed),
   the periodic checkpoints (distnav.train.checkpointer); stop cleanly at the first budget reached
   (distnav.train.budget), on Ctrl-C, or when a worker fails (its traceback is printed and :class:`WorkerFailed`
   raised). Every way out writes a final checkpoint; a disk that refuses it is one WriteFailed line.

The run directory and its files are described, read and written by :mod:`distnav.runs`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import os
import shutil
import signal
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator, cast

import torch
import torch.distributed as dist

from distnav.allocator import keep_freed_memory
from distnav.config import (AUTO_REGIONS, NO_REGIONS, ModelConfig, Precision, TaskConfig, load_regions_file,
                            load_task, with_auto_regions)
from distnav.env import NavEnv, load_world
from distnav.errors import ConfigError, DistnavError, WriteFailed
from distnav.model import RegionModels
from distnav.runs import (CONFIG_NAME, Checkpoint, RunDir, load_checkpoint, read_run_config, run_dir_of,
                          save_checkpoint, task_hash, this_machine, write_run_config)
from distnav.train.budget import Budget, FrameShare
from distnav.train.checkpointer import FIRST_CHECKPOINT_S, Checkpointer
from distnav.train_config import A3C_HEAD, TRAIN_GOALS, TrainConfig, check_resume_options, format_duration, goal_input
from distnav.train.counters import RebalanceSignals, SharedCounters
from distnav.train.distributed import OneRank, RankInfo, RankSync, deal_workers, init_process_group
from distnav.train.handoffs import HandoffWatch, handoff_jobs
from distnav.train.memory import MemoryEstimate, check_memory, estimate, gib
from distnav.train.precision_probe import training_precision
from distnav.train.progress import Echo, Progress
from distnav.train.runlog import ROLLING, RunLog
from distnav.train.shared_optim import SharedOptimizer, make_optimizer
from distnav.train.supervisor import Supervisor
from distnav.train.worker import WorkerSpec, served_regions, worker_context
from distnav.world.graph import write_graph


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
    kept: str | None = None
    """Which checkpoint evaluation uses, and why (the handoff validation's best), or None without validation."""
    handoffs: dict[str, float] = field(default_factory=dict)
    """Each head's weakest handoff at the last validation."""

    def summary(self) -> str:
        fps = self.frames / max(self.elapsed_s, 1e-9)
        lines = [
            f"{self.status}: {self.reason}; {self.frames:,} frames in {format_duration(self.elapsed_s)} ({fps:,.0f} frames/s)"
        ]
        for head, n in self.episodes.items():
            rate = self.success.get(head)
            rate_text = "-" if rate is None else f"{100 * rate:.0f}%"
            handoff = self.handoffs.get(head)
            handoff_text = "" if handoff is None else f"   weakest handoff {100 * handoff:.0f}%"
            lines.append(f"  {head:16s} {n:7,d} episodes   success (last {ROLLING}) {rate_text}{handoff_text}")
        lines.append(f"checkpoint: {self.checkpoint}")
        if self.kept:
            lines.append(self.kept)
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
    memory: MemoryEstimate | None = None
    """The peak memory this machine's share of the run is estimated to need (:mod:`distnav.train.memory`)."""

    @property
    def local_specs(self) -> list[WorkerSpec]:
        """The workers this process spawns."""
        if self.shares is None:
            return self.specs
        assert self.rank is not None, "the workers are dealt to ranks only on several machines (rank set)"
        return self.shares[self.rank.rank]

    @property
    def total_workers(self) -> int:
        return len(self.specs) if self.shares is None else sum(len(share) for share in self.shares)


# -------------------------------------------------------------------------------------------- 1. preparing a run
def _refuse_run_dir(run_dir: Path, force: bool) -> list[str]:
    """Refuse a run directory that holds a run (without ``force``) or cannot be written, creating nothing;
    → the training files it holds (``force``: to be removed once the run is checked)."""
    existing = RunDir(run_dir).has_training()
    if existing and not force:
        raise ConfigError(
            f"{run_dir}: a run already exists here ({', '.join(existing)}); continue it with --resume {run_dir}, "
            "overwrite it with --force, or choose another --out"
        )
    ancestor = run_dir  # the folder the run directory would be created in (or itself)
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    try:
        if not ancestor.is_dir():
            raise NotADirectoryError(errno.ENOTDIR, os.strerror(errno.ENOTDIR), str(ancestor))
        fd, probe = tempfile.mkstemp(prefix=".write-test.", dir=ancestor)
        os.close(fd)
        os.unlink(probe)
    except OSError as err:
        raise ConfigError(f"{run_dir}: cannot write the run directory ({err.strerror or err})") from None
    return existing


def _make_run_dir(run_dir: Path, existing: list[str]) -> None:
    """Create the run directory, and remove the earlier run's files ``existing`` (--force)."""
    try:
        run_dir.mkdir(parents=True, exist_ok=True)
    except OSError as err:
        raise ConfigError(f"{run_dir}: cannot write the run directory ({err.strerror or err})") from None
    for name in existing:
        target = run_dir / name
        shutil.rmtree(target) if target.is_dir() else target.unlink()


def _heads(cfg: TrainConfig, world) -> list[str]:
    """The models a run trains: one per region in play (every region; a shortened route: its regions), or
    the baseline's single one."""
    return [A3C_HEAD] if cfg.regions == NO_REGIONS else [world.region_names[k] for k in world.play_regions]


def _worker_specs(cfg: TrainConfig, task: TaskConfig, heads: list[str], regions: int) -> list[WorkerSpec]:
    """The run's workers: ``workers`` in all, or ``workers_per_region`` per region in play (``regions`` of them);
    the baseline runs the same number over the whole task. With fewer workers than regions, worker k serves
    regions k, k + W, k + 2W, … in turn."""
    total = cfg.workers if cfg.workers is not None else cfg.workers_per_region * regions
    specs = []
    for rank in range(total):
        serves: tuple[int, ...] = ()
        if cfg.regions == NO_REGIONS:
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
    regions = {None} if cfg.regions == NO_REGIONS else {heads[h] for spec in setup.specs for h in spec.homes}
    for region in sorted(regions, key=str):
        NavEnv(setup.task, region=region, cache=False, world=world, **cfg.env_options()).close()
    return setup


def _check_memory(setup: RunSetup, memory_check: bool) -> None:
    """Estimate the memory this machine's workers and trainer will need (on several machines: its share of the
    workers) and, with ``memory_check``, refuse a run that would not fit in one line (:func:`check_memory`)."""
    world = load_world(setup.task)
    episodes = sum(len(job.starts) for job in handoff_jobs(world, setup.cfg, setup.heads, setup.cfg.handoff_episodes))
    workers = -(-setup.total_workers // (dist.get_world_size() if dist.is_initialized() else 1))
    setup.memory = (check_memory(setup.cfg, workers, episodes) if memory_check
                    else estimate(setup.cfg, workers, episodes))


def model_for(model: ModelConfig, task: TaskConfig, goals: str = TRAIN_GOALS[0]) -> ModelConfig:
    """The model of a run on ``task`` training for ``goals``: ``model`` at the task's resolution, its goal frame
    resolved. The one place both are set (ModelConfig.resolution is derived: the task's agent.resolution);
    saved resolved in config.yaml. An any-goal run's heads read their goal relative to the robot unless told
    otherwise: at the same budget that crossed far more of the random episodes of Tasks 1 and 3 than the
    paper's global frame (experiments/results/anygoal/REPORT.md). In the robot's frame the goal enters in polar
    form (distance and bearing), as habitat-lab's PointNav goal does; the global frame keeps the paper's x, y."""
    frame, form = goal_input(goals, model.goal_frame, model.goal_format)
    return dataclasses.replace(model, resolution=task.agent.resolution, goal_frame=frame, goal_format=form)


def prepare(cfg: TrainConfig, agent_overrides: dict | None = None, force: bool = False,
            memory_check: bool = True) -> RunSetup:
    """Resolve and check a new run: options, task, run directory, regions, world, and (``memory_check``) whether
    its processes fit this machine's memory. Nothing is spawned.

    Refuse first, then spend: the options, the task file and the run directory (exists? writable?) are
    checked before the regions are found, the precision probed and the world loaded; the run directory is
    created (and a --force'd run's files removed) only once everything passed."""
    cfg.validate("train")
    task = load_task(cfg.task, **(agent_overrides or {}))
    if task.source:  # saved in config.yaml: resume, build-db and evaluate may run from another folder
        task = dataclasses.replace(task, source=str(Path(task.source).resolve()))
    run_dir = run_dir_of(cfg, task)  # the task's name, the profile and the method: no world needed
    existing = _refuse_run_dir(run_dir, force)
    if cfg.regions == AUTO_REGIONS:
        task = with_auto_regions(task)
    elif cfg.regions not in ("task", "none"):
        task = load_regions_file(cfg.regions, task)
    if task.auto_regions:  # found from the geometry once, here: config.yaml keeps them for build-db, evaluate, resume
        task = load_world(task).task
    if cfg.route_regions is not None:
        task = dataclasses.replace(task, route_regions=cfg.route_regions)
    resolved = dataclasses.replace(
        cfg.with_default_budget(), out=str(run_dir), eps=cfg.optimizer_eps, model=model_for(cfg.model, task, cfg.goals))
    precision, why = training_precision(resolved)  # probed at the task's resolution
    resolved = dataclasses.replace(resolved, precision=cast(Precision, precision))  # one of PRECISIONS
    resolved.validate("train")
    setup = _setup(resolved, task, run_dir)
    setup.precision_note = why
    _check_memory(setup, memory_check)
    _make_run_dir(run_dir, existing)
    return setup


def prepare_resume(run_dir: str | Path, given: dict | None = None,
                   memory_check: bool = True) -> tuple[RunSetup, Checkpoint]:
    """Reload a run to continue it. ``given``: the options the user gave; only the budgets (max_frames,
    time_budget, episodes) may be among them, and they replace the saved ones. ``memory_check``: as
    :func:`prepare`'s."""
    run_dir = Path(run_dir)
    check_resume_options(given or {})
    cfg, task, saved = read_run_config(run_dir)
    budgets = {k: v for k, v in (given or {}).items() if v is not None}
    cfg = dataclasses.replace(cfg, out=str(run_dir), **budgets)
    cfg.validate(f"{run_dir / CONFIG_NAME}: train")
    latest = RunDir(run_dir).checkpoint
    if not latest.is_file():
        raise ConfigError(
            f"{run_dir}: no {latest.name} to resume from (the run stopped before its first checkpoint, "
            f"{format_duration(FIRST_CHECKPOINT_S)} in); start it again with `distnav train ... --out {run_dir} --force`"
        )
    checkpoint = load_checkpoint(latest)
    reached = Budget.of(cfg).reached(checkpoint.counters, checkpoint.counters.get("elapsed_s", 0.0))
    if reached:
        raise ConfigError(f"{run_dir}: {reached} already; give a larger budget (--max-frames, --time-budget, --episodes)")
    setup = _setup(cfg, task, run_dir)
    setup.machines = list(saved.get("machines") or [])
    if checkpoint.models.region_names != setup.heads:
        raise ConfigError(f"{run_dir}: the checkpoint's regions {checkpoint.models.region_names} differ from "
                          f"{CONFIG_NAME}'s {setup.heads}")
    if checkpoint.task_hash != setup.task_hash:
        raise ConfigError(f"{run_dir}: the checkpoint belongs to another task or agent than {CONFIG_NAME} describes")
    _check_memory(setup, memory_check)
    return setup, checkpoint


def _write_config(setup: RunSetup) -> None:
    shares = setup.shares if setup.shares is not None else [setup.specs]
    workers = [{"rank": s.rank, "region": s.head, "seed": s.seed,
                **({"serves": [setup.heads[h] for h in s.serves]} if s.serves else {}),
                **({"on_rank": r} if setup.shares is not None else {})}
               for r, share in enumerate(shares) for s in share]
    here = this_machine()
    machines = setup.machines + ([here] if not setup.machines or setup.machines[-1] != here else [])
    write_run_config(setup.run_dir, setup.cfg, setup.task, setup.task_hash, setup.heads, workers, machines)
    if setup.cfg.goals != "task":  # what any-goal navigation plans on, saved beside the run's config
        write_graph(load_world(setup.task).graph, RunDir(setup.run_dir).graph)


# -------------------------------------------------------------------------------------------- the entry points
def train(cfg: TrainConfig, agent_overrides: dict | None = None, force: bool = False,
          echo: Echo | None = None, memory_check: bool = True) -> TrainResult:
    """Train a new run (see the module docstring). Raises ConfigError before spawning when it cannot start."""
    setup = prepare(cfg, agent_overrides, force, memory_check)
    _write_config(setup)
    return run(setup, None, echo)


def resume(run_dir: str | Path, echo: Echo | None = None, memory_check: bool = True, **given) -> TrainResult:
    """Continue a run from its last checkpoint, counters preserved; ``given`` may hold larger budgets
    (:data:`~distnav.train_config.BUDGETS`) and nothing else."""
    setup, checkpoint = prepare_resume(run_dir, given, memory_check)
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
        if setup.cfg.stop_handoffs is not None:
            raise ConfigError("train: --stop-handoffs works on one machine only (rank 0 validates; the ranks would "
                              "have to stop together); give a frame budget instead")
        shares = deal_workers(setup.specs, len(setup.heads), info.world_size, by_head=setup.cfg.regions != "none")
        setup = dataclasses.replace(setup, rank=info, shares=shares)
        if info.is_main:
            _write_config(setup)
        return run(setup, checkpoint, echo)
    finally:
        if dist.is_initialized():
            dist.destroy_process_group()


def run(setup: RunSetup, checkpoint: Checkpoint | None, echo: Echo | None = None) -> TrainResult:
    """Steps 2–4 of the module docstring for a prepared run (``checkpoint``: the state to resume from). The trainer's
    own process validates the handoffs: it keeps its freed memory too (:func:`~distnav.allocator.keep_freed_memory`)."""
    keep_freed_memory()
    echo = echo or (lambda text: print(text, file=sys.stderr, flush=True))
    world = load_world(setup.task)
    world.ensure_cache(setup.cfg.backend, progress=True)  # rendered once, before any worker starts
    if setup.cfg.views == "dense":  # (continuous motion's: the config's check refuses it on the lattice)
        world.ensure_views(setup.cfg.backend, progress=True)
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
    """One training session of a run, steps 3–4 of the module docstring, from one piece per job: the workers'
    :class:`Supervisor`, the run's :class:`Budget`, the :class:`Checkpointer`, the :class:`Progress` line and the
    rank synchroniser (:class:`RankSync` on several ranks, :class:`OneRank` alone)."""

    def __init__(self, setup: RunSetup, shared: RegionModels, optimizer: SharedOptimizer,
                 checkpoint: Checkpoint | None, echo: Echo):
        self.setup, self.cfg, self.shared, self.optimizer, self.echo = setup, setup.cfg, shared, optimizer, echo
        before = checkpoint.counters if checkpoint is not None else {}
        ctx, heads, workers = worker_context(), setup.heads, setup.total_workers
        self.counters = SharedCounters(ctx, len(heads), workers, before or None)
        self.signals = RebalanceSignals(ctx, len(heads), workers)
        self.budget = Budget.of(self.cfg)
        self.share = FrameShare(ctx, self.cfg.max_frames, len(setup.local_specs) / workers, self.counters.frames.value)
        self.main = setup.rank is None or setup.rank.is_main  # writes the run directory and the progress line
        self.log = RunLog(setup.run_dir if self.main else None, heads, self.cfg.tensorboard and self.main,
                          keep_rows=before.get("episodes_logged") if before else None,
                          rank=setup.rank.rank if setup.rank else 0)
        for head, n in zip(heads, self.counters.snapshot()["episodes"]):
            self.log.episodes[head] = n
        self.start_time = time.time() - float(before.get("elapsed_s", 0.0))
        specs = [dataclasses.replace(s, start_time=self.start_time) for s in setup.local_specs]
        self.workers = Supervisor(ctx, specs, self.counters, self.signals, self.share)
        self.status, self.reason = "budget", ""
        self.failure: str | None = None
        self.refused: WriteFailed | None = None
        """A checkpoint (or the log) the disk refused: the run stopped, and this is its one error line."""
        self.checkpoints = Checkpointer(setup.run_dir, self.cfg.checkpoint_interval, self.cfg.keep_checkpoints,
                                        self._write, self._state, enabled=self.main)
        self.progress = Progress(self.cfg, heads, self.log, echo, self.counters.frames.value,
                                 serving=self.cfg.rebalance is not None or any(s.serves for s in specs),
                                 enabled=self.main)
        self.sync = OneRank() if setup.rank is None else RankSync(
            setup.rank, shared, {s.head_index for s in specs}, self.counters, self.log, self.cfg.sync_mode,
            self.share, self.cfg.sync_interval)
        self.handoffs = HandoffWatch(setup.run_dir, self.cfg, load_world(setup.task), heads, self.counters.frames.value,
                                     self._snapshot, self._write_best, self.signals.publish_handoffs, echo,
                                     enabled=self.main)
        self.progress.handoffs = self.handoffs.weakest

    def elapsed(self) -> float:
        return time.time() - self.start_time

    # ---- the steps
    def spawn(self) -> None:
        """Start the workers (Supervisor.start); the main process says what trains."""
        self.workers.start(self.shared, self.optimizer)
        if not self.main:
            return
        cfg, heads = self.cfg, self.setup.heads
        self.echo(f"training {cfg.method} ({cfg.profile} profile): {len(heads)} model(s) {', '.join(heads)}; "
                  f"{self.setup.total_workers} workers × {cfg.envs_per_worker} envs at {cfg.model.resolution}², "
                  f"{cfg.precision} ({self.setup.precision_note}); run directory {self.setup.run_dir}")
        if self.setup.memory is not None:
            need = self.setup.memory
            self.echo(f"memory: about {gib(need.total)} at the peak ({need.workers} × {gib(need.worker_bytes)} for the "
                      f"workers, {gib(need.trainer_bytes)} for the trainer; estimated, distnav.train.memory)")
        for line in self.sync.describe(self.setup.shares, heads):
            self.echo(line)
        if self.log.tensorboard_note:
            self.echo(f"note: no TensorBoard event files ({self.log.tensorboard_note})")

    def watch(self, interrupted: threading.Event) -> None:
        """Log, report progress and checkpoint until a budget, Ctrl-C or a failure stops the run; then stop the
        workers and write the final checkpoint (whatever ended the loop)."""
        self.checkpoints.start()  # the periodic checkpoints and the progress line count from the workers' start
        self.progress.start(self.counters.frames.value)
        try:
            self._loop(interrupted)
        except KeyboardInterrupt:
            self.status, self.reason = "interrupted", "stopped by Ctrl-C"
        except WriteFailed as err:  # a periodic checkpoint the disk refused: stop, and still try the final one
            self.refused = err
            self.status, self.reason = "failed", str(err)
        except BaseException:
            self.status = "failed"  # the trainer itself: the workers are stopped and the state saved, then it propagates
            raise
        finally:
            self._stop()

    def result(self) -> TrainResult:
        if self.refused is not None:
            raise self.refused
        counters = self.counters.snapshot()
        latest = self.checkpoints.latest
        result = TrainResult(self.setup.run_dir, self.status, self.reason, int(counters["frames"]), self.elapsed(),
                             dict(zip(self.setup.heads, counters["episodes"])), self.log.success(), latest,
                             self.handoffs.summary(), self.handoffs.weakest())
        if self.status == "failed":
            raise WorkerFailed(f"{self.failure}\nthe run stopped; the last state is saved in {latest}")
        return result

    # ---- inside the watch loop
    def _loop(self, interrupted: threading.Event) -> None:
        while True:
            ended = self.sync.step(self._ended(interrupted))  # several ranks: each stop is decided together
            if ended is not None and ended[0] == "failed":
                self.failure = self.failure or ended[1]  # another rank's failure is this rank's too
            if ended:
                self.status, self.reason = ended
                return
            if self.budget.reached(self.counters.peek(), self.elapsed()):
                self.workers.stop()  # the time budget ends the workers' updates under way; the others stop themselves
            self.checkpoints.tick()
            if self.handoffs.tick(self.counters.frames.value, self.elapsed()):
                self.workers.stop()  # every handoff learnt: the run ends here, before its budget
            self.progress.tick(self.counters.frames.value, self.elapsed(), self.signals.training)

    def _ended(self, interrupted: threading.Event) -> tuple[str, str] | None:
        """(status, reason) when this process's part of the run is over: Ctrl-C, a failure, every worker done."""
        if interrupted.is_set():
            return "interrupted", "stopped by Ctrl-C"
        time.sleep(0.1)
        self.failure = self.workers.read(self.log) or self.failure or self.workers.dead_worker()
        self.signals.publish([self.log.recent[head] for head in self.setup.heads])  # for rebalancing
        if self.failure:
            return "failed", self.failure.splitlines()[0]
        if self.workers.all_exited():
            return "budget", (self.handoffs.stopped or self.budget.reached(self.counters.snapshot(), self.elapsed())
                              or "workers done")
        return None

    def _stop(self) -> None:
        """Stop the workers, synchronise the ranks a last time, write the final checkpoint, close the log."""
        self.workers.stop()  # a second Ctrl-C only raises the flag again: it cannot cut the final checkpoint short
        try:
            late_failure = self.workers.shutdown(self.log)
        except WriteFailed as err:  # episodes.csv refused the last rows: the checkpoint is still tried
            self.refused, late_failure = self.refused or err, None
        if late_failure and self.status == "budget":
            self.failure = late_failure
            self.status, self.reason = "failed", late_failure.splitlines()[0]
        failed = self.sync.finish((self.status, self.reason), self.echo)  # the last updates, counters, episodes
        if failed is not None:
            self.failure = self.failure or failed[1]
            self.status, self.reason = failed
        if self.status == "budget" and not self.handoffs.stopped:  # the last synchronisation adds the other ranks'
            self.reason = self.budget.reached(self.counters.snapshot(), self.elapsed()) or self.reason  # updates
        self.sync.close()
        try:
            self.checkpoints.save(self.status)
            if self.status == "budget":  # the final weights compete for best.pt too (not after Ctrl-C or a failure)
                self.handoffs.validate(self.elapsed(), final=True)
        except WriteFailed as err:  # the earlier checkpoint is kept; said in one line by result()
            self.refused = err
        finally:
            self.handoffs.close()
        try:
            self.log.close()
        except WriteFailed as err:
            self.refused = self.refused or err

    def _state(self) -> dict:
        """The counters a checkpoint saves (the log flushed first, so that episodes.csv holds every row counted)."""
        state = {**self.counters.snapshot(), "elapsed_s": self.elapsed(), "episodes_logged": self.log.rows}
        self.log.flush()
        return state

    def _snapshot(self) -> tuple[RegionModels, dict]:
        """A copy of the shared weights (workers may be stepping them) and the counters then, for a validation."""
        copy = RegionModels(self.cfg.model, self.setup.heads)
        copy.load_state_dict({k: v.detach().clone() for k, v in self.shared.state_dict().items()})
        return copy.use_precision(self.cfg.precision).eval(), {**self.counters.snapshot(), "elapsed_s": self.elapsed()}

    def _write_best(self, path: Path, models: RegionModels, counters: dict) -> None:
        save_checkpoint(path, models, None, counters, self.setup.task, self.setup.task_hash, self.cfg, "best")

    def _write(self, path: Path, state: dict, status: str) -> None:
        save_checkpoint(path, self.shared, self.optimizer, state, self.setup.task, self.setup.task_hash, self.cfg,
                        status)
