"""Collecting one A3C rollout: B environments stepped in lockstep for T steps, one batched forward per step.

:class:`EnvBatch` holds what carries over from one rollout to the next (observations, LSTM state,
the previous frames, the running episode statistics); :meth:`EnvBatch.collect` returns a
:class:`Rollout`, the (T, B, ...) tensors the loss needs. Three rules of the collection matter for
correctness, and the unit tests check each with a scripted env:

* a new episode starts from a zero LSTM state (the state is zeroed on the step after an episode ends);
* a truncated episode (time limit, or a region left the 'truncate' way) bootstraps from the critic's
  value of the state it stopped in, computed *before* the env is reset;
* the auxiliary decoder reconstructs each step's previous frame, except on the first step of an
  episode, which has none (``has_previous`` masks it).

Each rollout also measures the shared encoder's health: the fraction of embedding dimensions that
vary across its T·B frames (:data:`LIVE_STD`). A collapsed encoder — every ReLU of its last layer
dead, so every view gives the same embedding — has none, and its heads see no image.
"""

from __future__ import annotations

from collections import defaultdict
from dataclasses import dataclass
from typing import Callable

import numpy as np
import torch
import torch.nn.functional as F

from distnav.model import Hidden, RegionHead, RegionModels, images_to_tensor, previous_frame_target
from distnav.world.grid import FORWARD, LEFT, RIGHT
from distnav_runtime.rules import MASKED_LOGIT, blocked_forward

LIVE_STD = 1e-3
"""An embedding dimension is *live* in a rollout when its standard deviation across the rollout's frames
exceeds this (a healthy encoder's median is ~0.3; a collapsed one's is 0)."""

EpisodeEnd = Callable[[int, float, dict], None]
"""Called as ``on_episode_end(length, total_reward, info)`` when an episode ends."""


@dataclass
class Rollout:
    """T steps of B environments, stacked (T, B, ...); logits, values and embeddings carry gradients."""

    logits: torch.Tensor
    """(T, B, A) actor logits."""
    values: torch.Tensor
    """(T, B) critic values."""
    actions: torch.Tensor
    """(T, B) int64 sampled actions."""
    rewards: torch.Tensor
    """(T, B) float32."""
    terminated: torch.Tensor
    """(T, B) bool: the episode ended at this step with no future (target reached, or a 'fail' exit)."""
    ended: torch.Tensor
    """(T, B) bool: terminated or truncated at this step."""
    truncated_values: torch.Tensor
    """(T, B) critic's value of the state a truncated episode stopped in (0 elsewhere)."""
    last_value: torch.Tensor
    """(B,) value of the state after the last step."""
    embeddings: torch.Tensor | None = None
    """(T·B, E) for the auxiliary decoder (None without it), with the matching inputs and targets below."""
    last_actions: torch.Tensor | None = None
    """(T·B, 3) the displacement of the action that led to each step's frame."""
    previous_frames: torch.Tensor | None = None
    """(T·B, 3, r, r) the frame before each step's, at the decoder's resolution."""
    has_previous: torch.Tensor | None = None
    """(T·B,) bool: False on an episode's first step (no previous frame to reconstruct)."""
    live_dims: float = 1.0
    """The fraction of the embedding's dimensions that vary across the rollout's frames (> :data:`LIVE_STD`)."""
    inputs: "RolloutInputs | None" = None
    """What the model saw at each step, to play the rollout again with new weights (``keep_inputs``; PPO's epochs)."""
    blocked: torch.Tensor | None = None
    """(T, B) bool: the steps whose forward was masked (``mask_blocked``: the last forward moved nowhere); None:
    nothing masked. :func:`replay` masks them again."""

    def decoder_batch(self) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor] | None:
        """(embeddings, last_actions, previous_frames, has_previous) for the auxiliary decoder, kept together;
        None without it."""
        if (self.embeddings is None or self.last_actions is None or self.previous_frames is None
                or self.has_previous is None):
            return None
        return self.embeddings, self.last_actions, self.previous_frames, self.has_previous


@dataclass
class RolloutInputs:
    """A rollout's model inputs, (T, B, ...), and the LSTM state it started from: :func:`replay` recomputes it."""

    images: torch.Tensor
    """(T, B, H, W, 3) uint8, as the environments gave them: a quarter of the float images' bytes for each
    minibatch's gather and mirror flip; :func:`replay` converts them (:func:`~distnav.model.images_to_tensor`)."""
    goals: torch.Tensor
    """(T, B, 3)."""
    last_actions: torch.Tensor
    """(T, B, 3)."""
    poses: torch.Tensor
    """(T, B, 3)."""
    hidden: Hidden
    """((B, H), (B, H)): the LSTM state before the first step."""


MIRRORED_ACTIONS = (FORWARD, RIGHT, LEFT)
"""Each action's mirror image (index → the action it becomes): left and right swap."""


def reflect(poses: torch.Tensor) -> torch.Tensor:
    """(..., 3) poses, goals or displacements (x, y, θ) → their mirror image across the x axis, (x, −y, −θ): a goal
    and a pose reflected together give the robot-frame goal reflected (forward kept, left and the heading negated)."""
    return poses * poses.new_tensor([1.0, -1.0, -1.0])


def replay(model: RegionModels, head_name: str, rollout: Rollout, envs: torch.Tensor, mirror: bool = False
           ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """The rollout's environments ``envs`` (indices into B) played again by ``model``: the encoder on all their
    T·b frames at once, then the head over the whole sequence (:meth:`~distnav.model.RegionHead.sequence`) from the
    rollout's first LSTM state, zeroed after each end as :meth:`EnvBatch.collect` did → logits (T, b, A), values
    (T, b), embeddings (T·b, E) in time-major order. ``mirror``: the mirror image of the sequence — every image
    flipped left to right, the goals, poses and last displacements reflected (:func:`reflect`) — from the same
    first LSTM state (its mirror image is not known)."""
    (logits, values, embeddings), = _replay_sides(model, head_name, rollout, envs, (mirror,))
    return logits, values, embeddings


def replay_and_mirror(model: RegionModels, head_name: str, rollout: Rollout, envs: torch.Tensor
                      ) -> tuple[tuple[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]:
    """:func:`replay` of ``envs`` and the logits of its mirror image (``mirror=True``), in one pass of the encoder
    and the head over both side by side (2b sequences): the same numbers as the two calls, to float rounding, for
    one run of the LSTM's recurrence instead of two (PPO's epochs with the mirror loss) → ((logits, values,
    embeddings), mirrored logits)."""
    plain, (mirrored, _, _) = _replay_sides(model, head_name, rollout, envs, (False, True))
    return plain, mirrored


def _replay_sides(model: RegionModels, head_name: str, rollout: Rollout, envs: torch.Tensor, sides: tuple[bool, ...]
                  ) -> list[tuple[torch.Tensor, torch.Tensor, torch.Tensor]]:
    """:func:`replay` of ``envs`` once for each entry of ``sides`` (True: mirrored), all in one batch of
    len(sides)·b sequences → each side's (logits, values, embeddings)."""
    inputs = rollout.inputs
    assert inputs is not None, "collect the rollout with keep_inputs=True to replay it"
    T, b, k = inputs.images.shape[0], len(envs), len(sides)
    images, goals = inputs.images[:, envs], inputs.goals[:, envs]
    last_actions, poses = inputs.last_actions[:, envs], inputs.poses[:, envs]
    columns = [(images.flip(-2), reflect(goals), reflect(last_actions), reflect(poses)) if mirror
               else (images, goals, last_actions, poses) for mirror in sides]
    images, goals, last_actions, poses = (torch.cat(parts, 1) if k > 1 else parts[0] for parts in zip(*columns))
    embeddings = model.encoder(images_to_tensor(images.reshape(T * k * b, *images.shape[2:])))
    hidden = (inputs.hidden[0][envs].repeat(k, 1), inputs.hidden[1][envs].repeat(k, 1))
    logits, values = model.head(head_name).sequence(
        embeddings.view(T, k * b, -1), goals, hidden, last_actions, poses, (~rollout.ended[:, envs]).float().repeat(1, k))
    logits = logits.float()
    if rollout.blocked is not None:  # forward is its own mirror image: masked alike on both sides
        logits = mask_forward(logits, rollout.blocked[:, envs].repeat(1, k))
    values, per_frame = values.float(), embeddings.view(T, k * b, -1)
    return [(logits[:, i * b:(i + 1) * b], values[:, i * b:(i + 1) * b],
             per_frame[:, i * b:(i + 1) * b].reshape(T * b, -1) if k > 1 else embeddings) for i in range(k)]


def mask_forward(logits: torch.Tensor, blocked: torch.Tensor) -> torch.Tensor:
    """(..., A) logits with forward's set to :data:`~distnav_runtime.rules.MASKED_LOGIT` where (...) ``blocked``:
    its probability 0, the others' renormalised (the gradient reaches them, not it)."""
    column = torch.zeros(logits.shape[-1], dtype=torch.bool)
    column[FORWARD] = True
    return logits.masked_fill(blocked.unsqueeze(-1) & column, MASKED_LOGIT)


def mask_after_hit(logits: torch.Tensor, moved: np.ndarray, stepped: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
    """(n, A) logits masked by :func:`mask_forward` where the (n, 3) odometry ``moved`` reads a blocked forward
    (:func:`~distnav_runtime.rules.blocked_forward`, after at least one action: ``stepped``), and the (n,) mask."""
    blocked = torch.from_numpy(blocked_forward(moved, stepped))
    return mask_forward(logits, blocked), blocked


def _stack(observations: list[dict], key: str) -> np.ndarray:
    return np.stack([o[key] for o in observations])


def _act_on(model: RegionModels, head: RegionHead, observations: list[dict], hidden: Hidden, poses: np.ndarray):
    """``head``'s (logits, value, hidden) on a list of observations and the robots' (n, 3) poses, from
    ``hidden`` (for bootstrap values)."""
    return head(model.encoder(images_to_tensor(_stack(observations, "image"))),
                torch.from_numpy(_stack(observations, "goal")), hidden,
                torch.from_numpy(_stack(observations, "last_action")), torch.from_numpy(poses))


def _pose(info: dict) -> np.ndarray:
    """The (x, y, θ) the robot believes it has, from a NavEnv info: dead reckoning from the start — under continuous
    motion by its noisy odometry (``pose_estimate``), never the true pose; on the lattice the two are one."""
    return np.asarray(info.get("pose_estimate", info.get("pose", (0.0, 0.0, 0.0))), dtype=np.float32)


class EnvBatch:
    """B environments stepped in lockstep, and what carries over between rollouts: observations,
    LSTM state, the previous frames, the running episode statistics."""

    def __init__(self, envs: list, seed: int, model: RegionModels):
        self.envs = envs
        seeds = np.random.SeedSequence(seed).generate_state(len(envs))
        started = [env.reset(seed=int(s)) for env, s in zip(envs, seeds)]
        self.obs = [obs for obs, _ in started]
        self.poses = np.stack([_pose(info) for _, info in started])
        """(B, 3) each robot's pose (x, y, θ), for heads that read their goal in the robot's frame."""
        self.hidden = model.initial_hidden(len(envs))
        self.previous = images_to_tensor(_stack(self.obs, "image"))  # the frame before each env's current one
        self.has_previous = torch.zeros(len(envs), dtype=torch.bool)  # False right after a reset
        self.episode_return = np.zeros(len(envs))
        self.episode_length = np.zeros(len(envs), dtype=np.int64)

    def collect(self, model: RegionModels, head_name: str, steps: int, sampler: torch.Generator,
                on_episode_end: EpisodeEnd, aux: bool, keep_inputs: bool = False,
                mask_blocked: bool = False) -> Rollout:
        """Roll out ``steps`` steps of every env with one batched forward pass per step (``keep_inputs``: also keep
        what the model saw, :class:`RolloutInputs`, to :func:`replay` it; ``mask_blocked``: no forward right after a
        forward that moved nowhere, :func:`~distnav_runtime.rules.blocked_forward`)."""
        head = model.head(head_name)
        B = len(self.envs)
        hidden = (self.hidden[0].detach(), self.hidden[1].detach())  # carried over, cut from the last graph
        first_hidden = hidden
        record: dict[str, list[torch.Tensor]] = defaultdict(list)
        seen: list[torch.Tensor] = []  # the embeddings, for the encoder's health (live_dims)
        for _ in range(steps):
            frames = _stack(self.obs, "image")
            images = images_to_tensor(frames)
            embedding = model.encoder(images)
            seen.append(embedding.detach())
            last_action = torch.from_numpy(_stack(self.obs, "last_action"))
            goal, poses = torch.from_numpy(_stack(self.obs, "goal")), torch.from_numpy(self.poses.copy())
            logits, value, hidden = head(embedding, goal, hidden, last_action, poses)
            if keep_inputs:
                record["images"].append(torch.from_numpy(frames))
                record["goals"].append(goal)
                record["in_last_actions"].append(last_action)
                record["poses"].append(poses)
            if aux:  # decoded after the rollout, in one batch (it does not feed back into acting)
                record["embeddings"].append(embedding)
                record["last_actions"].append(last_action)
                record["previous_frames"].append(previous_frame_target(self.previous, model.config.target_resolution))
                record["has_previous"].append(self.has_previous)
            logits, value = logits.float(), value.float()  # fp32 from here on, also under bf16 autocast
            if mask_blocked:
                logits, blocked = mask_after_hit(logits, last_action.numpy(), self.has_previous.numpy())
                record["blocked"].append(blocked)
            actions = torch.multinomial(F.softmax(logits.detach(), dim=-1), 1, generator=sampler).squeeze(1)

            rewards, terminated, truncated = np.zeros(B, np.float32), np.zeros(B, bool), np.zeros(B, bool)
            for i, env in enumerate(self.envs):
                self.obs[i], rewards[i], terminated[i], truncated[i], info = env.step(int(actions[i]))
                self.poses[i] = _pose(info)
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
                    _, v, _ = _act_on(model, head, [self.obs[i] for i in idx], (hidden[0][idx], hidden[1][idx]),
                                      self.poses[idx.numpy()])
                truncated_values[idx] = v.float()
            for j in np.flatnonzero(ended):
                self.obs[j], info = self.envs[j].reset()
                self.poses[j] = _pose(info)
            self.previous = images
            self.has_previous = torch.from_numpy(~ended)
            keep = self.has_previous.float().unsqueeze(1)  # a new episode starts from a zero LSTM state
            hidden = (hidden[0] * keep, hidden[1] * keep)

            record["logits"].append(logits)
            record["values"].append(value)
            record["actions"].append(actions)
            record["rewards"].append(torch.from_numpy(rewards))
            record["terminated"].append(torch.from_numpy(terminated))
            record["ended"].append(torch.from_numpy(ended))
            record["truncated_values"].append(truncated_values)

        self.hidden = hidden
        with torch.no_grad():  # the state after the last step bootstraps the unfinished episodes
            _, last_value, _ = _act_on(model, head, self.obs, hidden, self.poses)
        per_step = ("logits", "values", "actions", "rewards", "terminated", "ended", "truncated_values")
        decoder_inputs = ("embeddings", "last_actions", "previous_frames", "has_previous")
        inputs = None
        if keep_inputs:
            inputs = RolloutInputs(torch.stack(record["images"]), torch.stack(record["goals"]),
                                   torch.stack(record["in_last_actions"]), torch.stack(record["poses"]), first_hidden)
        return Rollout(last_value=last_value.float(), live_dims=live_fraction(torch.cat(seen)), inputs=inputs,
                       blocked=torch.stack(record["blocked"]) if mask_blocked else None,
                       **{key: torch.stack(record[key]) for key in per_step},
                       **({key: torch.cat(record[key]) for key in decoder_inputs} if aux else {}))

    def close(self) -> None:
        for env in self.envs:
            env.close()


def live_fraction(embeddings: torch.Tensor) -> float:
    """The fraction of the columns of (N, E) ``embeddings`` whose standard deviation exceeds :data:`LIVE_STD`."""
    if len(embeddings) < 2:
        return 1.0
    return float((embeddings.float().std(dim=0) > LIVE_STD).float().mean())
