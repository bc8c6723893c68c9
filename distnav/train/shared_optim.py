"""Optimizers whose state lives in shared memory and that step lock-free (Hogwild), for current torch.

The optimizer is built once, in the main process, over the shared model's parameters; its state
(Adam's moments and step count, RMSprop's square average) is created eagerly and moved to shared
memory with :meth:`SharedOptimizer.share_memory`. Every worker process then holds the *same*
state tensors and the same parameters: a worker writes its own gradients into the shared
parameters' ``.grad`` (see :func:`push_gradients`) and calls ``step()``, which updates parameters
and state in place, without a lock — concurrent steps may interleave, as in Hogwild and A3C.

Why not torch.optim.Adam with shared state? Its state is created lazily on the first step (in
each process separately, so never shared) and its update code may replace tensors rather than
update them in place. Here the update is written out, in place, and tested against torch's own.
"""

from __future__ import annotations

import math
from typing import Iterable

import torch
import torch.nn as nn


class SharedOptimizer(torch.optim.Optimizer):
    """Base: eager per-parameter state, shared memory, steps only parameters that have a gradient."""

    def __init__(self, params: Iterable[torch.Tensor], defaults: dict):
        super().__init__(params, defaults)
        for group in self.param_groups:
            for p in group["params"]:
                self.state[p] = self.initial_state(p)

    def initial_state(self, p: torch.Tensor) -> dict[str, torch.Tensor]:
        raise NotImplementedError

    def share_memory(self) -> "SharedOptimizer":
        """Move every state tensor into shared memory (in place; call again after ``load_state_dict``)."""
        for state in self.state.values():
            for tensor in state.values():
                tensor.share_memory_()
        return self

    def is_shared(self) -> bool:
        return all(t.is_shared() for state in self.state.values() for t in state.values())

    def check_parameters(self, params: Iterable[torch.Tensor]) -> None:
        """Raise unless this optimizer steps exactly these parameter objects (a worker's start-up check)."""
        mine = [p for group in self.param_groups for p in group["params"]]
        theirs = list(params)
        if len(mine) != len(theirs) or any(a is not b for a, b in zip(mine, theirs)):
            raise RuntimeError("the shared optimizer does not hold the shared model's parameters")


class SharedAdam(SharedOptimizer):
    """Adam (Kingma & Ba) with bias correction; the same update as torch.optim.Adam (no weight decay)."""

    def __init__(self, params, lr: float = 1e-4, betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        super().__init__(params, {"lr": lr, "betas": betas, "eps": eps})

    def initial_state(self, p):
        return {
            "step": torch.zeros((), dtype=torch.int64),
            "exp_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
            "exp_avg_sq": torch.zeros_like(p, memory_format=torch.preserve_format),
        }

    @torch.no_grad()
    def step(self, closure=None):
        assert closure is None, "closures are not supported"
        for group in self.param_groups:
            beta1, beta2 = group["betas"]
            for p in group["params"]:
                if p.grad is None:
                    continue
                state = self.state[p]
                state["step"] += 1
                step = int(state["step"])  # shared: counts every worker's updates of this parameter
                exp_avg, exp_avg_sq = state["exp_avg"], state["exp_avg_sq"]
                exp_avg.mul_(beta1).add_(p.grad, alpha=1 - beta1)
                exp_avg_sq.mul_(beta2).addcmul_(p.grad, p.grad, value=1 - beta2)
                bias1 = 1 - beta1**step
                bias2 = 1 - beta2**step
                denom = (exp_avg_sq.sqrt() / math.sqrt(bias2)).add_(group["eps"])
                p.addcdiv_(exp_avg, denom, value=-group["lr"] / bias1)


class SharedRMSprop(SharedOptimizer):
    """RMSprop (the optimizer of the A3C paper, with shared statistics); the update of torch.optim.RMSprop."""

    def __init__(self, params, lr: float = 7e-4, alpha: float = 0.99, eps: float = 0.1):
        super().__init__(params, {"lr": lr, "alpha": alpha, "eps": eps})

    def initial_state(self, p):
        return {
            "step": torch.zeros((), dtype=torch.int64),
            "square_avg": torch.zeros_like(p, memory_format=torch.preserve_format),
        }

    @torch.no_grad()
    def step(self, closure=None):
        assert closure is None, "closures are not supported"
        for group in self.param_groups:
            for p in group["params"]:
                if p.grad is None:
                    continue
                state = self.state[p]
                state["step"] += 1
                square_avg = state["square_avg"]
                square_avg.mul_(group["alpha"]).addcmul_(p.grad, p.grad, value=1 - group["alpha"])
                p.addcdiv_(p.grad, square_avg.sqrt().add_(group["eps"]), value=-group["lr"])


def make_optimizer(name: str, params, lr: float, eps: float) -> SharedOptimizer:
    """``"adam"`` or ``"rmsprop"`` over ``params``; call ``share_memory()`` on the result."""
    if name == "adam":
        return SharedAdam(params, lr=lr, eps=eps)
    if name == "rmsprop":
        return SharedRMSprop(params, lr=lr, eps=eps)
    raise ValueError(f"unknown optimizer {name!r}")


# -------------------------------------------------------------------------------------------- moving weights
def pull_parameters(local: Iterable[nn.Module], shared: Iterable[nn.Module]) -> None:
    """Copy the shared weights into a worker's local modules (the rollout then acts on one snapshot)."""
    with torch.no_grad():
        for lm, sm in zip(local, shared, strict=True):
            for lp, sp in zip(lm.parameters(), sm.parameters(), strict=True):
                lp.copy_(sp)


def push_gradients(local: Iterable[nn.Module], shared: Iterable[nn.Module]) -> None:
    """Hand a worker's local gradients to the shared parameters, for the shared optimizer's step.

    The assignment is explicit and made every update: ``shared.grad`` becomes this process's local
    gradient tensor (``.grad`` is a per-process attribute, never in shared memory), so what the
    optimizer reads is exactly this worker's gradient. :func:`clear_gradients` undoes it after the step.
    """
    for lm, sm in zip(local, shared, strict=True):
        for lp, sp in zip(lm.parameters(), sm.parameters(), strict=True):
            sp.grad = lp.grad


def clear_gradients(shared: Iterable[nn.Module]) -> None:
    for sm in shared:
        for sp in sm.parameters():
            sp.grad = None
