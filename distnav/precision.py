"""Numeric precision of training and inference: fp32, or bf16 autocast on CPUs with bf16 matrix engines.

With ``bf16``, forward passes (and so the backward of their matrix products) run under
``torch.autocast("cpu", dtype=torch.bfloat16)``: convolutions and linear layers compute in bf16 on
the CPU's AMX/AVX-512-BF16 units, while the weights, gradients and optimizer state stay fp32 (the
shared master copy is untouched) and losses, returns and GAE are computed in fp32. ``auto`` picks
bf16 only where the CPU has AMX tiles and AVX-512-BF16 (where a one-thread bf16 1024² matmul runs
about 7× fp32 on our machine); elsewhere bf16 is emulated and slower, so ``auto`` is fp32 there.
"""

from __future__ import annotations

import contextlib

import torch

from distnav.config import PRECISIONS


def cpu_has_bf16_engines() -> bool:
    """True when this CPU has AMX tiles and AVX-512-BF16 (torch's own capability checks)."""
    try:
        return bool(torch.cpu._is_amx_tile_supported() and torch.cpu._is_avx512_bf16_supported())
    except AttributeError:  # a torch without the checks: assume none
        return False


def resolve_precision(precision: str) -> tuple[str, str]:
    """``auto`` → ``bf16`` or ``fp32`` for this CPU; → (precision, why), the reason in a few words."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision {precision!r} is not one of {', '.join(PRECISIONS)}")
    if precision != "auto":
        return precision, "as asked"
    if cpu_has_bf16_engines():
        return "bf16", "auto: this CPU has AMX and AVX-512-BF16"
    return "fp32", "auto: this CPU has no bf16 matrix engines"


def autocast(precision: str):
    """The context a forward pass runs in: bf16 autocast on the CPU, or nothing for fp32."""
    if precision == "bf16":
        return torch.autocast("cpu", dtype=torch.bfloat16)
    return contextlib.nullcontext()


def memory_format(precision: str) -> torch.memory_format:
    """channels-last for bf16 (oneDNN's bf16 convolutions want it), the usual layout for fp32."""
    return torch.channels_last if precision == "bf16" else torch.contiguous_format
