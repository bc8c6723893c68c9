"""One A3C worker: steps B environments of a region, learns, and updates the shared model lock-free.

The loop, top to bottom (:func:`train_worker`), after asking its head scheduler which head to train
(distnav.train.schedule):

1. pull the shared weights (encoder, decoder, that head) into a local copy;
2. collect a rollout of ``n_steps`` steps of the head's B environments, one batched forward pass per step;
3. GAE over the rollout, the A3C loss plus the auxiliary reconstruction loss, backward;
4. clip, push the local gradients to the shared parameters, step the shared optimizer.

With ``algo: ppo`` steps 3–4 are PPO's (:func:`ppo_update`): the rollout, collected without gradients, is played
again (:func:`~distnav.train.rollout.replay`) for ``ppo_epochs`` epochs of ``ppo_minibatches`` minibatches of its
environments, each a clipped-surrogate loss, a push and a step, the shared weights pulled again after each.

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
from typing import Any, Callable

import torch
import torch.nn.functional as F

from distnav.allocator import keep_freed_memory
from distnav.config import TaskConfig
from distnav.env import NavEnv, load_world
from distnav.model import RegionModels
from distnav.precision import autocast, memory_format
from distnav.train.a3c import (LossTerms, a3c_loss, gae, mirror_loss, next_state_values, ppo_loss,
                              reconstruction_loss)
from distnav.train.budget import Budget, FrameShare
from distnav.train_config import TrainConfig
from distnav.train.counters import RebalanceSignals, SharedCounters
from distnav.train.distributed import share_cores_as_one_machine
from distnav.train.rollout import MIRRORED_ACTIONS, EpisodeEnd, Rollout, replay, replay_and_mirror
from distnav.train.schedule import HeadScheduler, RebalancingScheduler
from distnav.train.shared_optim import SharedOptimizer, clear_gradients, pull_parameters, push_gradients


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


def rollout_loss(model: RegionModels, rollout: Rollout, cfg: TrainConfig, frames: int = 0) -> LossTerms:
    """GAE returns, the A3C loss, and the auxiliary task: each step's embedding and last action → the frame before;
    ``frames``: the run's frames so far (the entropy bonus's weight, :meth:`TrainConfig.entropy_weight`)."""
    next_values = next_state_values(rollout.values.detach(), rollout.last_value, rollout.truncated_values, rollout.ended)
    advantages, returns = gae(
        rollout.rewards, rollout.values, next_values, rollout.terminated, rollout.ended, cfg.gamma, cfg.gae_lambda
    )
    aux = torch.zeros(())
    decoded = rollout.decoder_batch()
    if decoded is not None:
        embeddings, last_actions, previous_frames, has_previous = decoded
        predicted = model.reconstruct(embeddings, last_actions).float()
        aux = reconstruction_loss(predicted, previous_frames, has_previous)
    return a3c_loss(rollout.logits, rollout.actions, rollout.values, advantages, returns, aux,
                    cfg.value_coef, cfg.entropy_weight(frames), cfg.aux_weight)


def ppo_update(local: RegionModels, local_parts: list, shared_parts: list, optimizer: SharedOptimizer,
               rollout: Rollout, name: str, cfg: TrainConfig, sampler: torch.Generator,
               frames: int = 0) -> tuple[LossTerms, float]:
    """PPO's update of one rollout (collected with ``keep_inputs``, no gradients): GAE on its values, then
    ``ppo_epochs`` epochs, each over ``ppo_minibatches`` random minibatches of its environments (whole sequences,
    for the LSTM) — replay, clipped-surrogate loss (:func:`~distnav.train.a3c.ppo_loss`) plus the auxiliary loss
    (and, with ``mirror_weight``, in the first ``mirror_epochs`` epochs, the mirror-symmetry loss of the minibatch
    replayed mirrored beside it, :func:`~distnav.train.rollout.replay_and_mirror` and
    :func:`~distnav.train.a3c.mirror_loss`, in ``total``), backward, clip, push, step, pull — → the last minibatch's
    loss and gradient norm."""
    next_values = next_state_values(rollout.values, rollout.last_value, rollout.truncated_values, rollout.ended)
    advantages, returns = gae(rollout.rewards, rollout.values, next_values, rollout.terminated, rollout.ended,
                              cfg.gamma, cfg.gae_lambda)
    old_log_probs = F.log_softmax(rollout.logits, -1).gather(-1, rollout.actions.unsqueeze(-1)).squeeze(-1)
    T, B = rollout.actions.shape
    decoded = rollout.decoder_batch()
    mirrored_epochs = cfg.ppo_epochs if cfg.mirror_epochs is None else cfg.mirror_epochs
    for epoch in range(cfg.ppo_epochs):
        for envs in torch.randperm(B, generator=sampler).chunk(cfg.ppo_minibatches):
            mirrored = None
            if cfg.mirror_weight and epoch < mirrored_epochs:  # both sides in one pass (replay_and_mirror)
                (logits, values, embeddings), mirrored = replay_and_mirror(local, name, rollout, envs)
            else:
                logits, values, embeddings = replay(local, name, rollout, envs)
            aux = torch.zeros(())
            if decoded is not None:  # the decoder's inputs and targets, (T·B, ...) time-major
                _, last_actions, previous_frames, has_previous = decoded
                rows = (torch.arange(T).unsqueeze(1) * B + envs.unsqueeze(0)).reshape(-1)
                predicted = local.reconstruct(embeddings, last_actions[rows]).float()
                aux = reconstruction_loss(predicted, previous_frames[rows], has_previous[rows])
            loss = ppo_loss(logits, rollout.actions[:, envs], old_log_probs[:, envs], values, advantages[:, envs],
                            returns[:, envs], aux, cfg.ppo_clip, cfg.value_coef, cfg.entropy_weight(frames), cfg.aux_weight,
                            normalise=cfg.ppo_advantages == "minibatch")
            if mirrored is not None:
                symmetry = mirror_loss(logits, mirrored, MIRRORED_ACTIONS)
                loss = dataclasses.replace(loss, total=loss.total + cfg.mirror_weight * symmetry)
            local.zero_grad()
            loss.total.backward()
            grad_norm = torch.nn.utils.clip_grad_norm_(local.parameters(), cfg.max_grad_norm)
            push_gradients(local_parts, shared_parts)
            optimizer.step()
            clear_gradients(shared_parts)
            pull_parameters(local_parts, shared_parts)
    return loss, float(grad_norm)


def head_scheduler(spec: WorkerSpec, heads: list[str], signals: RebalanceSignals,
                   counters: SharedCounters) -> HeadScheduler:
    """The worker's :class:`~distnav.train.schedule.HeadScheduler`: its own regions in turn, or with ``rebalance``
    lent to the regions still learning; a head's episode budget counts as learnt."""
    cfg = spec.train
    budget = Budget.of(cfg)

    def open_envs(head: int) -> list[NavEnv]:
        target = spec if head == spec.head_index else dataclasses.replace(
            spec, head=heads[head], head_index=head, region=heads[head])
        return make_envs(target)

    args = (spec.rank, spec.head_index, spec.homes, spec.seed, open_envs, signals,
            lambda: budget.heads_done(counters.episodes))
    if cfg.rebalance is None:
        return HeadScheduler(*args)
    return RebalancingScheduler(*args, num_heads=len(heads), threshold=cfg.rebalance,
                                home_every=cfg.rebalance_home_every)


def train_worker(
    spec: WorkerSpec,
    shared: RegionModels,
    optimizer: SharedOptimizer,
    counters: SharedCounters,
    report: Callable[[tuple], None],
    should_stop: Callable[[], bool],
    signals: RebalanceSignals | None = None,
) -> None:
    """The worker loop; returns when ``should_stop()``. ``report`` receives ``("episode", row)`` per
    finished episode and ``("update", stats)`` per update. Which head each update trains, and on which
    environments, is the scheduler's (:func:`head_scheduler`; ``signals``: rebalancing's, None: unshared)."""
    cfg = spec.train
    torch.manual_seed(spec.seed)
    sampler = torch.Generator().manual_seed(spec.seed)
    optimizer.check_parameters(shared.parameters())
    heads = shared.region_names
    scheduler = head_scheduler(spec, heads, signals or RebalanceSignals(None, len(heads), spec.rank + 1), counters)
    local = RegionModels(shared.config, [heads[h] for h in scheduler.heads]).to(  # type: ignore[call-overload]
        memory_format=memory_format(cfg.precision))  # torch's stubs for Module.to omit memory_format=
    aux = local.decoder is not None and cfg.aux_weight > 0
    episode_end = episode_reporter(spec, heads, counters, report)
    update = 0
    while not should_stop():
        head = scheduler.next(update)
        name = heads[head]
        masked = cfg.mask_blocked
        local_parts, shared_parts = local.region_modules(name), shared.region_modules(name)
        # 1. Pull the shared weights into the local copy: the rollout acts on one snapshot.
        pull_parameters(local_parts, shared_parts)
        # 2. Collect a rollout: n steps of the head's B environments (bf16: forward passes under autocast, weights fp32).
        if cfg.algo == "ppo":  # 3–4 as PPO's epochs over the rollout, replayed (ppo_update)
            with autocast(cfg.precision):
                with torch.no_grad():
                    rollout = scheduler.envs(head, local).collect(local, name, cfg.n_steps, sampler, episode_end(head),
                                                                  aux, keep_inputs=True, mask_blocked=masked)
                loss, grad_norm = ppo_update(local, local_parts, shared_parts, optimizer, rollout, name, cfg, sampler,
                                             int(counters.frames.value))
        else:
            with autocast(cfg.precision):
                rollout = scheduler.envs(head, local).collect(local, name, cfg.n_steps, sampler, episode_end(head), aux,
                                                              mask_blocked=masked)
                # 3. Returns, loss (in fp32: the rollout's tensors are), local gradients.
                loss = rollout_loss(local, rollout, cfg, int(counters.frames.value))
            local.zero_grad()
            loss.total.backward()
            grad_norm = float(torch.nn.utils.clip_grad_norm_(local.parameters(), cfg.max_grad_norm))
            # 4. Hand the gradients to the shared parameters and step them, without a lock (Hogwild).
            push_gradients(local_parts, shared_parts)
            optimizer.step()
            clear_gradients(shared_parts)
        frames = counters.add_update(cfg.envs_per_worker * cfg.n_steps, head)
        update += 1
        report(("update", update_stats(spec.rank, name, frames, loss, float(grad_norm), rollout.live_dims)))
    scheduler.close()


def episode_reporter(spec: WorkerSpec, heads: list[str], counters: SharedCounters,
                     report: Callable[[tuple], None]) -> Callable[[int], EpisodeEnd]:
    """head → the callback that counts and reports each finished episode of that head (an episodes.csv row)."""
    def of_head(head: int) -> EpisodeEnd:
        def episode_end(length: int, total_reward: float, info: dict) -> None:
            episode, _ = counters.finish_episode(head, spec.rank)
            report(("episode", {
                "worker": spec.rank, "region": heads[head], "episode": episode, "length": length,
                "return": round(total_reward, 4), "success": int(bool(info["is_success"])),
                "collisions": int(info["collisions"]), "frames": int(counters.frames.value),
                "wall_time": round(time.time() - spec.start_time, 3),
            }))
        return episode_end
    return of_head


def update_stats(rank: int, region: str, frames: int, loss: LossTerms, grad_norm: float, live_dims: float) -> dict:
    """One update's message (TensorBoard's <region>/train/* scalars; live_dims: the collapse warning's)."""
    return {"worker": rank, "region": region, "frames": frames, "loss": loss.total.item(),
            "policy_loss": loss.policy.item(), "value_loss": loss.value.item(), "entropy": loss.entropy.item(),
            "aux_loss": loss.aux.item(), "grad_norm": grad_norm, "live_dims": live_dims}


def stop_rule(spec: WorkerSpec, counters: SharedCounters, share: FrameShare,
              stopping: Callable[[], bool]) -> Callable[[], bool]:
    """The worker's ``should_stop``, asked before each update: the trainer stops it (``stopping()``), or the run's
    :class:`~distnav.train.budget.Budget` is reached — its frames, its time, or the episodes of the worker's
    own regions (rebalancing: of every region, since the worker can still help the others). While this rank's
    :class:`~distnav.train.budget.FrameShare` is used (several ranks), it waits for the next synchronisation."""
    budget = Budget.of(spec.train)
    heads = None if spec.train.rebalance is not None else spec.homes

    def should_stop() -> bool:
        while not stopping():
            counts = counters.peek()
            if budget.reached(counts, time.time() - spec.start_time, heads):
                return True
            if not share.used(counts["frames"]):
                return False
            time.sleep(SHARE_WAIT_S)
        return True
    return should_stop


SHARE_WAIT_S = 0.05
"""How often a worker whose rank used its share of the frames looks again (several ranks)."""


def worker_context() -> multiprocessing.context.BaseContext:
    """The start method of the workers: forked by a server that imported torch once (distnav.train.forkserver)."""
    ctx = multiprocessing.get_context("forkserver")
    ctx.set_forkserver_preload(["distnav.train.forkserver"])
    return ctx


def enter_worker_process(environ: dict[str, str] | None) -> None:
    """A worker's first step: the trainer's environment (``environ``; a forked worker has its server's), Ctrl-C
    left to the trainer, SIGTERM's default back (the fork server ignores it), one thread, freed memory kept
    (:func:`~distnav.allocator.keep_freed_memory`)."""
    if environ is not None:
        os.environ.clear()
        os.environ.update(environ)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process handles Ctrl-C and stops us
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    share_cores_as_one_machine()
    keep_freed_memory()
    torch.set_num_threads(1)


class Outbox:
    """A worker's reports to the trainer, sent once an update as one ``("batch", [...])`` message: a queue put
    takes a lock, wakes the queue's feeder thread and pickles, which per finished episode of a short-episode
    run was ~5 % of a worker's time (a py-spy profile of the suite's tiny learning runs)."""

    def __init__(self, channel: Any):
        self.channel = channel
        self.pending: list[tuple] = []

    def put(self, message: tuple) -> None:
        self.pending.append(message)
        if message[0] == "update":
            self.flush()

    def flush(self) -> None:
        if self.pending:
            self.channel.put(("batch", self.pending))
            self.pending = []


def run_worker(spec: WorkerSpec, handoff: Any, counters: SharedCounters, signals: RebalanceSignals,
               share: FrameShare, messages: Any, stop: Any, environ: dict[str, str] | None = None) -> None:
    """Entry point of a worker process (:func:`enter_worker_process`, then train until :func:`stop_rule`);
    errors reported. ``handoff``: this worker's queue, on which the trainer puts ``(shared model, shared
    optimizer)``."""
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
        outbox = Outbox(messages)
        try:
            train_worker(spec, shared, optimizer, counters, report=outbox.put,
                         should_stop=stop_rule(spec, counters, share, stopping), signals=signals)
        finally:
            outbox.flush()
    except BaseException as err:
        messages.put(("error", spec.rank, f"{type(err).__name__}: {err}", traceback.format_exc()))
        raise SystemExit(1)
    messages.put(("done", spec.rank))
