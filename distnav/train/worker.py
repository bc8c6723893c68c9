"""One A3C worker: steps B environments of its region, learns, and updates the shared model lock-free.

The loop, top to bottom (:func:`train_worker`):

1. pull the shared weights (encoder, decoder, this region's head) into a local copy;
2. roll out ``n_steps`` steps of all B environments, one batched forward pass per step;
3. GAE over the rollout, the A3C loss plus the auxiliary reconstruction loss, backward;
4. clip, push the local gradients to the shared parameters, step the shared optimizer.

Why a local copy, rather than Hogwild directly on the shared parameters? The rollout then acts
and back-propagates through one consistent snapshot of the weights (A3C's θ' ← θ), while other
workers keep writing to the shared ones; the update itself is applied lock-free to shared memory.
"""

from __future__ import annotations

import dataclasses
import multiprocessing
import multiprocessing.context
import os
import queue
import signal
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable, Sequence

import torch

from distnav.config import TaskConfig
from distnav.env import NavEnv, load_world
from distnav.model import RegionModels
from distnav.precision import autocast, memory_format
from distnav.train.a3c import LossTerms, a3c_loss, gae, next_state_values, reconstruction_loss
from distnav.train.config import TrainConfig
from distnav.train.distributed import share_cores_as_one_machine
from distnav.train.rollout import EnvBatch, Rollout
from distnav.train.runlog import ROLLING
from distnav.train.shared_optim import SharedOptimizer, clear_gradients, pull_parameters, push_gradients


class SharedCounters:
    """Counters every process reads and workers update under a lock: frames, updates, episodes.

    ``episodes[k]`` counts the finished episodes of head k (a region, or the A3C baseline's one
    model), ``head_frames[k]`` the frames spent on it; ``worker_episodes[rank]`` the episodes of one
    worker. Besides these (saved in checkpoints), what rebalancing reads: the rolling success of
    each head as the main process last computed it (``rolling[k]``, over ``rolling_n[k]`` episodes)
    and the head each worker trains now (``training[rank]``). Built from a multiprocessing context.
    """

    def __init__(self, ctx, num_heads: int, num_workers: int, start: dict | None = None):
        start = start or {}
        self.lock = ctx.Lock()
        self.frames = ctx.Value("q", int(start.get("frames", 0)), lock=False)
        self.updates = ctx.Value("q", int(start.get("updates", 0)), lock=False)
        self.episodes = ctx.Array("q", list(start.get("episodes", [0] * num_heads)), lock=False)
        self.head_frames = ctx.Array("q", list(start.get("head_frames", [0] * num_heads)), lock=False)
        # a run resumed with another number of workers (another number of ranks) keeps the first ones' counts
        worker_episodes = (list(start.get("worker_episodes", [])) + [0] * num_workers)[:num_workers]
        self.worker_episodes = ctx.Array("q", worker_episodes, lock=False)
        self.rolling = ctx.Array("d", [0.0] * num_heads, lock=False)
        self.rolling_n = ctx.Array("q", [0] * num_heads, lock=False)
        self.training = ctx.Array("q", [-1] * num_workers, lock=False)

    def add_update(self, frames: int, head: int = 0) -> int:
        """Count one update of ``frames`` frames of head ``head``; → the total frames after it."""
        with self.lock:
            self.frames.value += frames
            self.head_frames[head] += frames
            self.updates.value += 1
            return self.frames.value

    def finish_episode(self, head: int, rank: int) -> tuple[int, int]:
        """Count one finished episode; → (its number in its region, its number for the worker), from 1."""
        with self.lock:
            self.episodes[head] += 1
            self.worker_episodes[rank] += 1
            return self.episodes[head], self.worker_episodes[rank]

    COUNTS = ("frames", "updates", "episodes", "head_frames", "worker_episodes")
    """The counters a checkpoint saves, in the order of :meth:`flat`."""

    def flat(self) -> list[int]:
        """Every saved counter in one list (for summing over the ranks of a multi-machine run)."""
        snap = self.snapshot()
        return [snap["frames"], snap["updates"]] + snap["episodes"] + snap["head_frames"] + snap["worker_episodes"]

    def add_flat(self, values: list[int]) -> None:
        """Add a list shaped like :meth:`flat` (the other ranks' increments)."""
        with self.lock:
            self.frames.value += values[0]
            self.updates.value += values[1]
            k = 2
            for array in (self.episodes, self.head_frames, self.worker_episodes):
                for i in range(len(array)):
                    array[i] += values[k + i]
                k += len(array)

    def snapshot(self) -> dict:
        """All counters. Read without the lock when a worker killed while holding it keeps it held."""
        locked = self.lock.acquire(timeout=2.0)
        try:
            return {
                "frames": int(self.frames.value),
                "updates": int(self.updates.value),
                "episodes": list(self.episodes),
                "head_frames": list(self.head_frames),
                "worker_episodes": list(self.worker_episodes),
            }
        finally:
            if locked:
                self.lock.release()


@dataclass
class WorkerSpec:
    """What one worker trains (picklable: it is sent to the worker process)."""

    rank: int
    """Worker index over the whole run, 0 … W−1."""
    head: str
    """Name of the region model it trains (a region, or the baseline's 'all')."""
    head_index: int
    region: str | None
    """The region its environments are confined to (None: the whole task)."""
    task: TaskConfig
    train: TrainConfig
    start_time: float
    """time.time() the run's wall clock counts from (earlier sessions' time already subtracted)."""
    serves: tuple[int, ...] = ()
    """Fewer workers than regions: the heads this worker trains in turn, one update each (its own first);
    empty: its own head alone."""

    @property
    def seed(self) -> int:
        return self.train.seed + self.rank

    @property
    def homes(self) -> tuple[int, ...]:
        """The heads this worker is there for (rebalancing may lend it to others)."""
        return self.serves or (self.head_index,)


def served_regions(rank: int, workers: int, regions: int) -> tuple[int, ...]:
    """With fewer workers than regions, the regions worker ``rank`` of ``workers`` serves in turn: rank,
    rank + workers, rank + 2·workers, …; () where there are enough workers for one region each."""
    return tuple(range(rank, regions, workers)) if workers < regions else ()


def make_envs(spec: WorkerSpec) -> list[NavEnv]:
    """The worker's B environments, reading the prebuilt observation cache."""
    world = load_world(spec.task)
    cfg = spec.train
    return [
        NavEnv(spec.task, region=spec.region, backend=cfg.backend, cache=True, world=world, **cfg.env_options())
        for _ in range(cfg.envs_per_worker)
    ]


def rollout_loss(model: RegionModels, rollout: Rollout, cfg: TrainConfig) -> LossTerms:
    """GAE returns, the A3C loss, and the auxiliary task: each step's embedding and last action → the frame before."""
    next_values = next_state_values(rollout.values.detach(), rollout.last_value, rollout.truncated_values, rollout.ended)
    advantages, returns = gae(
        rollout.rewards, rollout.values, next_values, rollout.terminated, rollout.ended, cfg.gamma, cfg.gae_lambda
    )
    aux = torch.zeros(())
    if rollout.embeddings is not None:
        predicted = model.decoder(rollout.embeddings, rollout.last_actions).float()
        aux = reconstruction_loss(predicted, rollout.previous_frames, rollout.has_previous)
    return a3c_loss(rollout.logits, rollout.actions, rollout.values, advantages, returns, aux,
                    cfg.value_coef, cfg.entropy_coef, cfg.aux_weight)


def choose_head(home: int, rank: int, update: int, rolling: Sequence[float], rolling_n: Sequence[int],
                threshold: float | None, home_every: int, done: Sequence[bool] = ()) -> int:
    """The head a worker trains in its next update (rebalancing; ``threshold`` None: always ``home``).

    A head is *learnt* when its rolling success over the last :data:`ROLLING` episodes is at least
    ``threshold`` (or its episode budget is used: ``done``). A worker whose home head is still
    learning stays home. Once it is learnt, the worker trains the heads still learning — spread
    evenly, worker ``rank`` takes the ``rank``-th of them, weakest first — except one update in
    ``home_every``, which it spends at home, so its head's success stays measured and a head that
    falls back below the threshold gets its worker back."""
    def learnt(h: int) -> bool:
        return (h < len(done) and done[h]) or (rolling_n[h] >= ROLLING and rolling[h] >= threshold)

    if threshold is None or not learnt(home) or update % home_every == 0:
        return home
    learning = sorted((h for h in range(len(rolling)) if not learnt(h)),
                      key=lambda h: (rolling[h] if rolling_n[h] else 0.0, h))
    return learning[rank % len(learning)] if learning else home


def train_worker(
    spec: WorkerSpec,
    shared: RegionModels,
    optimizer: SharedOptimizer,
    counters: SharedCounters,
    report: Callable[[tuple], None],
    should_stop: Callable[[], bool],
) -> None:
    """The worker loop; returns when ``should_stop()``. ``report`` receives ``("episode", row)`` per
    finished episode and ``("update", stats)`` per update.

    A worker serving several regions (``spec.serves``) trains them in turn, one update each, and with
    ``rebalance`` it may train other regions than its own (:func:`choose_head`): it keeps one batch of
    environments per region it has visited, so each region's episodes pause between its updates and go
    on where they stopped."""
    cfg = spec.train
    torch.manual_seed(spec.seed)
    sampler = torch.Generator().manual_seed(spec.seed)
    optimizer.check_parameters(shared.parameters())
    heads = shared.region_names
    local_heads = heads if cfg.rebalance is not None else [heads[h] for h in spec.homes]
    local = RegionModels(shared.config, local_heads).to(memory_format=memory_format(cfg.precision))
    aux = local.decoder is not None and cfg.aux_weight > 0
    batches: dict[int, EnvBatch] = {}
    frames_per_update = cfg.envs_per_worker * cfg.n_steps

    def env_batch(head: int) -> EnvBatch:
        if head not in batches:
            target = spec if head == spec.head_index else dataclasses.replace(
                spec, head=heads[head], head_index=head, region=heads[head])
            seed = spec.seed if head == spec.head_index else spec.seed + 7919 * (head + 1)
            batches[head] = EnvBatch(make_envs(target), seed, local)
        return batches[head]

    def episode_end_of(head: int) -> Callable[[int, float, dict], None]:
        def episode_end(length: int, total_reward: float, info: dict) -> None:
            episode, _ = counters.finish_episode(head, spec.rank)
            report(("episode", {
                "worker": spec.rank, "region": heads[head], "episode": episode, "length": length,
                "return": round(total_reward, 4), "success": int(bool(info["is_success"])),
                "collisions": int(info["collisions"]), "frames": int(counters.frames.value),
                "wall_time": round(time.time() - spec.start_time, 3),
            }))
        return episode_end

    update = 0
    while not should_stop():
        done = _episodes_done(cfg, counters)
        homes = [h for h in spec.homes if not (done and done[h])] or spec.homes  # regions served in turn
        head = choose_head(homes[update % len(homes)], spec.rank, update, counters.rolling, counters.rolling_n,
                           cfg.rebalance, cfg.rebalance_home_every, done)
        counters.training[spec.rank] = head
        name = heads[head]
        local_parts, shared_parts = local.region_modules(name), shared.region_modules(name)
        # 1. Pull the shared weights into the local copy: the rollout acts on one snapshot.
        pull_parameters(local_parts, shared_parts)
        # 2. Roll out n steps of all B environments (bf16: forward passes under autocast, weights fp32).
        with autocast(cfg.precision):
            rollout = env_batch(head).collect(local, name, cfg.n_steps, sampler, episode_end_of(head), aux)
            # 3. Returns, loss (in fp32: the rollout's tensors are), local gradients.
            loss = rollout_loss(local, rollout, cfg)
        local.zero_grad()
        loss.total.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(local.parameters(), cfg.max_grad_norm)
        # 4. Hand the gradients to the shared parameters and step them, without a lock (Hogwild).
        push_gradients(local_parts, shared_parts)
        optimizer.step()
        clear_gradients(shared_parts)
        frames = counters.add_update(frames_per_update, head)
        update += 1
        report(("update", {
            "worker": spec.rank, "region": name, "frames": frames, "loss": loss.total.item(),
            "policy_loss": loss.policy.item(), "value_loss": loss.value.item(), "entropy": loss.entropy.item(),
            "aux_loss": loss.aux.item(), "grad_norm": float(grad_norm), "live_dims": rollout.live_dims,
        }))
    for batch in batches.values():
        batch.close()


def _episodes_done(cfg: TrainConfig, counters: SharedCounters) -> list[bool]:
    """Which heads have their episode budget (none without one)."""
    return [] if cfg.episodes is None else [n >= cfg.episodes for n in counters.episodes]


def worker_budget_used(spec: WorkerSpec, counters: SharedCounters) -> bool:
    """The frame budget (all workers) or this region's episode budget is used up (rebalancing: every
    region's, since the worker can still help the others)."""
    cfg = spec.train
    if cfg.max_frames is not None and counters.frames.value >= cfg.max_frames:
        return True
    if cfg.episodes is None:
        return False
    if cfg.rebalance is not None:
        return all(_episodes_done(cfg, counters))
    return all(counters.episodes[h] >= cfg.episodes for h in spec.homes)


def worker_context() -> multiprocessing.context.BaseContext:
    """The start method of the workers: forked by a server that imported torch once (distnav.train.forkserver)."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["distnav.train.forkserver"])
    return ctx


def enter_worker_process(environ: dict[str, str] | None) -> None:
    """A worker's first step: the trainer's environment (``environ``; a forked worker has its server's), Ctrl-C
    left to the trainer, SIGTERM's default back (the fork server ignores it), one thread."""
    if environ is not None:
        os.environ.clear()
        os.environ.update(environ)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process handles Ctrl-C and stops us
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    share_cores_as_one_machine()
    torch.set_num_threads(1)


def run_worker(spec: WorkerSpec, handoff: Any, counters: SharedCounters, messages: Any, stop: Any,
               environ: dict[str, str] | None = None) -> None:
    """Entry point of a worker process (:func:`enter_worker_process`, then train); errors reported.
    ``handoff``: this worker's queue, on which the trainer puts ``(shared model, shared optimizer)``."""
    enter_worker_process(environ)
    parent = multiprocessing.parent_process()  # a trainer killed outright (SIGKILL) must not leave us running
    stopping = lambda: stop.is_set() or (parent is not None and not parent.is_alive())  # noqa: E731
    try:
        while True:  # the trainer may stop, or die, before it hands the model over
            try:
                shared, optimizer = handoff.get(timeout=0.5)
                break
            except queue.Empty:
                if stopping():
                    messages.put(("done", spec.rank))
                    return
        train_worker(
            spec, shared, optimizer, counters, report=messages.put,
            should_stop=lambda: stopping() or worker_budget_used(spec, counters),
        )
    except BaseException as err:
        messages.put(("error", spec.rank, f"{type(err).__name__}: {err}", traceback.format_exc()))
        raise SystemExit(1)
    messages.put(("done", spec.rank))
