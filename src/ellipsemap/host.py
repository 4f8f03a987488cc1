"""The machine a figure was measured on: the CPU's name, cores, SIMD class and native bf16 (Linux
``/proc/cpuinfo``). Every timing the project reports names it: users' CPUs differ."""

from __future__ import annotations

import os
import platform
from pathlib import Path

# CPU feature flags (Linux /proc/cpuinfo names) that mean native bf16 matrix arithmetic
NATIVE_BF16_FLAGS = ("amx_bf16", "avx512_bf16")


def _cpuinfo(key_names: tuple[str, ...], cpuinfo: str | Path) -> str | None:
    """The value of the first ``/proc/cpuinfo`` line whose key is one of ``key_names``."""
    try:
        text = Path(cpuinfo).read_text()
    except OSError:
        return None
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key.strip() in key_names:
            return value.strip()
    return None


def cpu_flags(cpuinfo: str | Path = "/proc/cpuinfo") -> frozenset[str]:
    """The CPU's feature flags (empty where ``/proc/cpuinfo`` does not exist: not Linux)."""
    return frozenset((_cpuinfo(("flags", "Features"), cpuinfo) or "").split())


def cpu_name(cpuinfo: str | Path = "/proc/cpuinfo") -> str:
    return _cpuinfo(("model name",), cpuinfo) or platform.processor() or platform.machine() or "unknown CPU"


def describe(cpuinfo: str | Path = "/proc/cpuinfo") -> str:
    """e.g. ``AMD EPYC 7B13, 2 cores, AVX2, no native bf16``."""
    flags = cpu_flags(cpuinfo)
    simd = "AVX-512" if "avx512f" in flags else ("AVX2" if "avx2" in flags else "no AVX2")
    native = [f for f in NATIVE_BF16_FLAGS if f in flags]
    bf16 = f"native bf16 ({', '.join(native)})" if native else "no native bf16"
    return f"{cpu_name(cpuinfo)}, {os.cpu_count()} cores, {simd}, {bf16}"
