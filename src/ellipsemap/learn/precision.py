"""The training precision for the machine at hand (``train.precision: auto``).

bf16 autocast is fast only where the hardware computes bf16 natively: on a CPU with AMX or
AVX512_BF16, on a GPU that supports it (Ampere and later). Elsewhere it is emulated and many
times slower than fp32 on a CPU, or not available (16-mixed on an older GPU). An explicit
precision always wins; ``auto`` is resolved once, before the run's fingerprint is taken.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

from ellipsemap.host import NATIVE_BF16_FLAGS, cpu_flags


@dataclass(frozen=True)
class PrecisionChoice:
    precision: str  # Lightning's precision string
    reason: str  # one line for the log, the metrics and the model card


def _cuda_state() -> tuple[bool, bool]:
    """(a CUDA device is usable, it supports bf16)."""
    if not torch.cuda.is_available():
        return False, False
    return True, bool(torch.cuda.is_bf16_supported())


def choose_precision(
    requested: str,
    accelerator: str = "auto",
    flags: frozenset[str] | None = None,
    cuda: tuple[bool, bool] | None = None,
) -> PrecisionChoice:
    """``requested`` unless it is ``auto``; then bf16-mixed where bf16 is native, else fp32 on a
    CPU and 16-mixed on a GPU. ``flags`` and ``cuda`` stand in for the machine's (tests)."""
    requested = str(requested)
    if requested != "auto":
        return PrecisionChoice(requested, f"{requested} as configured")
    accelerator = str(accelerator)
    on_gpu = accelerator in ("gpu", "cuda")
    if accelerator == "auto" or on_gpu:
        available, bf16 = cuda if cuda is not None else _cuda_state()
        if available:
            return (
                PrecisionChoice("bf16-mixed", "auto: the GPU computes bf16 natively")
                if bf16
                else PrecisionChoice("16-mixed", "auto: the GPU has no bf16, fp16 with loss scaling")
            )
        if on_gpu:
            return PrecisionChoice("32-true", "auto: no CUDA device found, fp32")
    flags = cpu_flags() if flags is None else flags
    native = [f for f in NATIVE_BF16_FLAGS if f in flags]
    if native:
        return PrecisionChoice("bf16-mixed", f"auto: the CPU has native bf16 ({', '.join(native)})")
    return PrecisionChoice(
        "32-true",
        "auto: the CPU has no native bf16 (no AMX / AVX512_BF16), where bf16 "
        "autocast is emulated and many times slower: fp32",
    )
