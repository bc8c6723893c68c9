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

import multiprocessing
import signal
import time
import traceback
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import torch
import torch.nn.functional as F

from distnav.config import TaskConfig
from distnav.model import RegionModels, images_to_tensor, previous_frame_target
from distnav.train.a3c import LossTerms, a3c_loss, gae, next_state_values, reconstruction_loss
from distnav.train.config import TrainConfig
from distnav.train.shared_optim import SharedOptimizer, clear_gradients, pull_parameters, push_gradients


class SharedCounters:
    """Counters every process reads and workers update under a lock: frames, updates, episodes.

    ``episodes[k]`` counts the finished episodes of head k (a region, or the A3C baseline's one
    model); ``worker_episodes[rank]`` those of one worker. Built from a multiprocessing context.
    """

    def __init__(self, ctx, num_heads: int, num_workers: int, start: dict | None = None):
        start = start or {}
        self.lock = ctx.Lock()
        self.frames = ctx.Value("q", int(start.get("frames", 0)), lock=False)
        self.updates = ctx.Value("q", int(start.get("updates", 0)), lock=False)
        self.episodes = ctx.Array("q", list(start.get("episodes", [0] * num_heads)), lock=False)
        self.worker_episodes = ctx.Array("q", list(start.get("worker_episodes", [0] * num_workers)), lock=False)

    def add_update(self, frames: int) -> int:
        """Count one update of ``frames`` frames; → the total frames after it."""
        with self.lock:
            self.frames.value += frames
            self.updates.value += 1
            return self.frames.value

    def finish_episode(self, head: int, rank: int) -> tuple[int, int]:
        """Count one finished episode; → (its number in its region, its number for the worker), from 1."""
        with self.lock:
            self.episodes[head] += 1
            self.worker_episodes[rank] += 1
            return self.episodes[head], self.worker_episodes[rank]

    def snapshot(self) -> dict:
        """All counters. Read without the lock when a worker killed while holding it keeps it held."""
        locked = self.lock.acquire(timeout=2.0)
        try:
            return {
                "frames": int(self.frames.value),
                "updates": int(self.updates.value),
                "episodes": list(self.episodes),
                "worker_episodes": list(self.worker_episodes),
            }
        finally:
            if locked:
                self.lock.release()


@dataclass
class WorkerSpec:
    """What one worker trains (picklable, for the spawn start method)."""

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

    @property
    def seed(self) -> int:
        return self.train.seed + self.rank


def make_envs(spec: WorkerSpec) -> list:
    """The worker's B environments, reading the prebuilt observation cache."""
    from distnav.env import NavEnv, load_world

    world = load_world(spec.task)
    cfg = spec.train
    return [
        NavEnv(spec.task, region=spec.region, backend=cfg.backend, cache=True, world=world, **cfg.env_kwargs())
        for _ in range(cfg.envs_per_worker)
    ]


def _stack(observations: list[dict], key: str) -> np.ndarray:
    return np.stack([o[key] for o in observations])


def _act_on(model: RegionModels, head, observations: list[dict], hidden):
    """``head``'s (logits, value, hidden) on a list of observations, from ``hidden`` (for bootstrap values)."""
    return head(model.encoder(images_to_tensor(_stack(observations, "image"))),
                torch.from_numpy(_stack(observations, "goal")), hidden,
                torch.from_numpy(_stack(observations, "last_action")))


@dataclass
class Rollout:
    """T steps of B environments, stacked (T, B, ...); logits, values and embeddings carry gradients."""

    logits: torch.Tensor
    values: torch.Tensor
    actions: torch.Tensor
    rewards: torch.Tensor
    terminated: torch.Tensor
    ended: torch.Tensor
    """Terminated or truncated at this step."""
    truncated_values: torch.Tensor
    """Critic's value of the state a truncated episode stopped in (0 elsewhere)."""
    last_value: torch.Tensor
    """(B,) value of the state after the last step."""
    embeddings: torch.Tensor | None
    """(T·B, E) for the auxiliary decoder (None without it), with the matching inputs and targets below."""
    last_actions: torch.Tensor | None
    previous_frames: torch.Tensor | None
    has_previous: torch.Tensor | None


class EnvBatch:
    """B environments stepped in lockstep, and what carries over between rollouts: observations,
    LSTM state, the previous frames, the running episode statistics."""

    def __init__(self, envs: list, seed: int, model: RegionModels):
        self.envs = envs
        seeds = np.random.SeedSequence(seed).generate_state(len(envs))
        self.obs = [env.reset(seed=int(s))[0] for env, s in zip(envs, seeds)]
        self.hidden = model.initial_hidden(len(envs))
        self.previous = images_to_tensor(_stack(self.obs, "image"))  # the frame before each env's current one
        self.has_previous = torch.zeros(len(envs), dtype=torch.bool)  # False right after a reset
        self.episode_return = np.zeros(len(envs))
        self.episode_length = np.zeros(len(envs), dtype=np.int64)

    def collect(self, model: RegionModels, head_name: str, steps: int, sampler: torch.Generator,
                on_episode_end: Callable[[int, float, dict], None], aux: bool) -> Rollout:
        """Roll out ``steps`` steps of every env with one batched forward pass per step."""
        head = model.head(head_name)
        B = len(self.envs)
        hidden = (self.hidden[0].detach(), self.hidden[1].detach())  # carried over, cut from the last graph
        logits_, values_, actions_, rewards_, terminated_, ended_, truncated_values_ = [], [], [], [], [], [], []
        embeddings_, last_actions_, previous_, valid_ = [], [], [], []
        for _ in range(steps):
            images = images_to_tensor(_stack(self.obs, "image"))
            embedding = model.encoder(images)
            last_action = torch.from_numpy(_stack(self.obs, "last_action"))
            logits, value, hidden = head(embedding, torch.from_numpy(_stack(self.obs, "goal")), hidden, last_action)
            if aux:  # decoded after the rollout, in one batch (it does not feed back into acting)
                embeddings_.append(embedding)
                last_actions_.append(last_action)
                previous_.append(previous_frame_target(self.previous, model.config.target_resolution))
                valid_.append(self.has_previous)
            actions = torch.multinomial(F.softmax(logits.detach(), dim=-1), 1, generator=sampler).squeeze(1)

            rewards, terminated, truncated = np.zeros(B, np.float32), np.zeros(B, bool), np.zeros(B, bool)
            for i, env in enumerate(self.envs):
                self.obs[i], rewards[i], terminated[i], truncated[i], info = env.step(int(actions[i]))
                self.episode_return[i] += rewards[i]
                self.episode_length[i] += 1
                if terminated[i] or truncated[i]:
                    on_episode_end(int(self.episode_length[i]), float(self.episode_return[i]), info)
                    self.episode_return[i], self.episode_length[i] = 0.0, 0
            ended = terminated | truncated

            # A truncated episode bootstraps from the value of the state it stopped in, before the reset.
            truncated_values = torch.zeros(B)
            if truncated.any():
                idx = torch.from_numpy(np.flatnonzero(truncated))
                with torch.no_grad():
                    _, v, _ = _act_on(model, head, [self.obs[i] for i in idx], (hidden[0][idx], hidden[1][idx]))
                truncated_values[idx] = v
            for i in np.flatnonzero(ended):
                self.obs[i], _ = self.envs[i].reset()
            self.previous = images
            self.has_previous = torch.from_numpy(~ended)
            keep = self.has_previous.float().unsqueeze(1)  # a new episode starts from a zero LSTM state
            hidden = (hidden[0] * keep, hidden[1] * keep)

            logits_.append(logits)
            values_.append(value)
            actions_.append(actions)
            rewards_.append(torch.from_numpy(rewards))
            terminated_.append(torch.from_numpy(terminated))
            ended_.append(torch.from_numpy(ended))
            truncated_values_.append(truncated_values)

        self.hidden = hidden
        with torch.no_grad():  # the state after the last step bootstraps the unfinished episodes
            _, last_value, _ = _act_on(model, head, self.obs, hidden)
        cat = lambda items: torch.cat(items) if aux else None  # noqa: E731
        return Rollout(
            torch.stack(logits_), torch.stack(values_), torch.stack(actions_), torch.stack(rewards_),
            torch.stack(terminated_), torch.stack(ended_), torch.stack(truncated_values_), last_value,
            cat(embeddings_), cat(last_actions_), cat(previous_), cat(valid_),
        )

    def close(self) -> None:
        for env in self.envs:
            env.close()


def rollout_loss(model: RegionModels, rollout: Rollout, cfg: TrainConfig) -> LossTerms:
    """GAE returns, the A3C loss, and the auxiliary task: each step's embedding and last action → the frame before."""
    next_values = next_state_values(rollout.values.detach(), rollout.last_value, rollout.truncated_values, rollout.ended)
    advantages, returns = gae(
        rollout.rewards, rollout.values, next_values, rollout.terminated, rollout.ended, cfg.gamma, cfg.gae_lambda
    )
    aux = torch.zeros(())
    if rollout.embeddings is not None:
        predicted = model.decoder(rollout.embeddings, rollout.last_actions)
        aux = reconstruction_loss(predicted, rollout.previous_frames, rollout.has_previous)
    return a3c_loss(rollout.logits, rollout.actions, rollout.values, advantages, returns, aux,
                    cfg.value_coef, cfg.entropy_coef, cfg.aux_weight)


def train_worker(
    spec: WorkerSpec,
    shared: RegionModels,
    optimizer: SharedOptimizer,
    counters: SharedCounters,
    report: Callable[[tuple], None],
    should_stop: Callable[[], bool],
) -> None:
    """The worker loop; returns when ``should_stop()``. ``report`` receives ``("episode", row)`` per
    finished episode and ``("update", stats)`` per update."""
    cfg = spec.train
    torch.manual_seed(spec.seed)
    sampler = torch.Generator().manual_seed(spec.seed)
    optimizer.check_parameters(shared.parameters())
    local = RegionModels(shared.config, [spec.head])
    local_parts, shared_parts = local.region_modules(spec.head), shared.region_modules(spec.head)
    aux = local.decoder is not None and cfg.aux_weight > 0
    envs = EnvBatch(make_envs(spec), spec.seed, local)
    frames_per_update = len(envs.envs) * cfg.n_steps

    def episode_end(length: int, total_reward: float, info: dict) -> None:
        episode, _ = counters.finish_episode(spec.head_index, spec.rank)
        report(("episode", {
            "worker": spec.rank, "region": spec.head, "episode": episode, "length": length,
            "return": round(total_reward, 4), "success": int(bool(info["is_success"])),
            "collisions": int(info["collisions"]), "frames": int(counters.frames.value),
            "wall_time": round(time.time() - spec.start_time, 3),
        }))

    while not should_stop():
        # 1. Pull the shared weights into the local copy: the rollout acts on one snapshot.
        pull_parameters(local_parts, shared_parts)
        # 2. Roll out n steps of all B environments.
        rollout = envs.collect(local, spec.head, cfg.n_steps, sampler, episode_end, aux)
        # 3. Returns, loss, local gradients.
        loss = rollout_loss(local, rollout, cfg)
        local.zero_grad()
        loss.total.backward()
        grad_norm = torch.nn.utils.clip_grad_norm_(local.parameters(), cfg.max_grad_norm)
        # 4. Hand the gradients to the shared parameters and step them, without a lock (Hogwild).
        push_gradients(local_parts, shared_parts)
        optimizer.step()
        clear_gradients(shared_parts)
        frames = counters.add_update(frames_per_update)
        report(("update", {
            "worker": spec.rank, "region": spec.head, "frames": frames, "loss": loss.total.item(),
            "policy_loss": loss.policy.item(), "value_loss": loss.value.item(), "entropy": loss.entropy.item(),
            "aux_loss": loss.aux.item(), "grad_norm": float(grad_norm),
        }))
    envs.close()


def budget_reached(spec: WorkerSpec, counters: SharedCounters) -> bool:
    """The frame budget (all workers) or this region's episode budget is used up."""
    cfg = spec.train
    if cfg.max_frames is not None and counters.frames.value >= cfg.max_frames:
        return True
    return cfg.episodes is not None and counters.episodes[spec.head_index] >= cfg.episodes


def run_worker(spec: WorkerSpec, shared: RegionModels, optimizer: SharedOptimizer, counters: SharedCounters,
               messages: Any, stop: Any) -> None:
    """Entry point of a worker process: one thread, Ctrl-C left to the main process, errors reported."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process handles Ctrl-C and stops us
    torch.set_num_threads(1)
    parent = multiprocessing.parent_process()  # a trainer killed outright (SIGKILL) must not leave us running
    try:
        train_worker(
            spec, shared, optimizer, counters, report=messages.put,
            should_stop=lambda: stop.is_set() or budget_reached(spec, counters)
            or (parent is not None and not parent.is_alive()),
        )
    except BaseException as err:
        messages.put(("error", spec.rank, f"{type(err).__name__}: {err}", traceback.format_exc()))
        raise SystemExit(1)
    messages.put(("done", spec.rank))
