"""The A3C maths, as pure functions on tensors: GAE, the actor-critic loss (and PPO's clipped one), the auxiliary loss.

Shapes: T rollout steps × B environments. An episode *ends* at step t when it terminated (reached
its target: the value after it is 0) or was truncated (left the region, hit the step limit: the
value after it is the critic's estimate of the state it stopped in, ``next_values[t]``).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F


def next_state_values(
    values: torch.Tensor, last_value: torch.Tensor, truncated_values: torch.Tensor, episode_end: torch.Tensor
) -> torch.Tensor:
    """(T, B) value of the state after each step.

    values[t + 1] inside an episode; ``last_value`` (B,) after the rollout's last step; and where an
    episode ended at t, ``truncated_values[t]`` (the critic on the state the episode stopped in;
    ignored for terminated steps, whose next value GAE multiplies by zero).
    """
    nxt = torch.cat([values[1:], last_value.unsqueeze(0)], dim=0)
    return torch.where(episode_end, truncated_values, nxt)


def gae(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    episode_end: torch.Tensor,
    gamma: float,
    lam: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Generalised advantage estimation over a (T, B) rollout → (advantages, returns), both (T, B).

    δ_t = r_t + γ·V(s_{t+1})·(1 − terminated_t) − V(s_t);  A_t = δ_t + γλ·(1 − end_t)·A_{t+1}.
    A truncated step bootstraps from ``next_values`` (the value of where it stopped); a
    terminated one does not; neither lets the advantage of the next episode leak back.
    Returns are A_t + V(s_t), the critic's λ-return targets. No gradient flows through.
    """
    rewards, values, next_values = rewards.detach(), values.detach(), next_values.detach()
    keep_value = 1.0 - terminated.float()
    keep_trace = 1.0 - episode_end.float()
    advantages = torch.zeros_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in reversed(range(rewards.shape[0])):
        delta = rewards[t] + gamma * next_values[t] * keep_value[t] - values[t]
        running = delta + gamma * lam * keep_trace[t] * running
        advantages[t] = running
    return advantages, advantages + values


@dataclass
class LossTerms:
    """One update's loss and its raw parts (tensors with gradients; ``.item()`` them for logging)."""

    total: torch.Tensor
    """value_coef·value + policy − entropy_coef·entropy + aux_weight·aux (PPO with mirror_weight: + mirror_weight·the
    mirror-symmetry loss, :func:`mirror_loss`)."""
    policy: torch.Tensor
    """−E[log π(a|s)·A]."""
    value: torch.Tensor
    """E[½(R − V)²]."""
    entropy: torch.Tensor
    """E[H(π(·|s))]."""
    aux: torch.Tensor
    """Reconstruction error of the previous frame (0 without the auxiliary task)."""


def a3c_loss(
    logits: torch.Tensor,
    actions: torch.Tensor,
    values: torch.Tensor,
    advantages: torch.Tensor,
    returns: torch.Tensor,
    aux: torch.Tensor,
    value_coef: float,
    entropy_coef: float,
    aux_weight: float,
) -> LossTerms:
    """A3C's loss over a (T, B) rollout, means over all T·B steps.

    logits (T, B, A); actions (T, B) int64; values (T, B) with gradient; advantages and returns
    (T, B), treated as constants; aux, the scalar reconstruction loss.
    """
    log_probs = F.log_softmax(logits, dim=-1)
    chosen = log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    policy = -(chosen * advantages.detach()).mean()
    value = 0.5 * (returns.detach() - values).pow(2).mean()
    entropy = -(log_probs.exp() * log_probs).sum(-1).mean()
    total = policy + value_coef * value - entropy_coef * entropy + aux_weight * aux
    return LossTerms(total, policy, value, entropy, aux)


def ppo_loss(
    logits: torch.Tensor,
    actions: torch.Tensor,
    old_log_probs: torch.Tensor,
    values: torch.Tensor,
    advantages: torch.Tensor,
    returns: torch.Tensor,
    aux: torch.Tensor,
    clip: float,
    value_coef: float,
    entropy_coef: float,
    aux_weight: float,
    normalise: bool = True,
) -> LossTerms:
    """PPO's clipped surrogate (Schulman et al. 2017) over a (T, b) minibatch of a rollout, means over its steps.

    ratio = π(a|s) / π_old(a|s); policy = −E[min(ratio·Â, clip(ratio, 1 − clip, 1 + clip)·Â)], Â the advantages
    normalised over the minibatch (mean 0, std 1) — or, with ``normalise`` False, as given; value and entropy as :func:`a3c_loss`. ``old_log_probs`` (T, b):
    log π_old(a|s) of the actions taken, from the rollout's own forward pass.
    """
    log_probs = F.log_softmax(logits, dim=-1)
    chosen = log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    advantages = advantages.detach()
    normalised = ((advantages - advantages.mean()) / (advantages.std(unbiased=False) + 1e-8) if normalise
                  else advantages)
    ratio = (chosen - old_log_probs.detach()).exp()
    policy = -torch.min(ratio * normalised, ratio.clamp(1.0 - clip, 1.0 + clip) * normalised).mean()
    value = 0.5 * (returns.detach() - values).pow(2).mean()
    entropy = -(log_probs.exp() * log_probs).sum(-1).mean()
    total = policy + value_coef * value - entropy_coef * entropy + aux_weight * aux
    return LossTerms(total, policy, value, entropy, aux)


def mirror_loss(logits: torch.Tensor, mirrored_logits: torch.Tensor, mirrored_actions: tuple[int, ...]) -> torch.Tensor:
    """The mirror-symmetry loss (Yu, Turk and Liu 2018, "Learning symmetric and low-energy locomotion"), as a KL:
    E[KL(π(·|s) with its actions mirrored ‖ π(·|mirror(s)))] over the steps, both sides with their gradients.
    ``logits`` and ``mirrored_logits`` (..., A) of the same steps and of their mirror images; ``mirrored_actions``:
    each action's mirror image (left ↔ right)."""
    target = F.log_softmax(logits, dim=-1)[..., list(mirrored_actions)]
    return F.kl_div(F.log_softmax(mirrored_logits, dim=-1), target, log_target=True, reduction="none").sum(-1).mean()


def reconstruction_loss(predicted: torch.Tensor, target: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Mean squared error of the previous-frame estimate, over the steps that have a previous frame.

    predicted and target (N, 3, r, r); valid (N,) bool — False on an episode's first step.
    """
    per_step = (predicted - target).pow(2).flatten(1).mean(1)
    weight = valid.float()
    return (per_step * weight).sum() / weight.sum().clamp(min=1.0)
