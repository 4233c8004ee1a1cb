"""Which dtype the PRM scores in: `resolve_dtype("auto" | "fp32" | "bf16", device)` (pure torch, no Drake).

Policy (`"auto"`, the default of `RoVerPrm`, `PrmSystem`, `LoopSettings`, `rover-drake eval` and the benches):
bf16 only where it is native, i.e. on CUDA GPUs that support bf16, and on CPUs that report `avx512_bf16` or
`amx_bf16` in /proc/cpuinfo; fp32 everywhere else. On a CPU without native bf16 (e.g. AVX2 only) PyTorch emulates
bf16 matmuls, which can run hundreds of times slower than fp32, so bf16 there is never a speed-up.
`torch.backends.cpu.get_cpu_capability()` ("AVX2", "AVX512", ...) does not say whether AVX512-BF16 is present,
so it is recorded but not used. Where /proc/cpuinfo cannot be read (not Linux), a small timed matmul probe
decides: bf16 counts as native when it is no more than `PROBE_MAX_SLOWDOWN` times slower than fp32.

fp32 stays exact (the cached scorer matches the full forward to < 1e-5); bf16 is the fast path whose ranking
was checked against fp32 on the shipped checkpoint (see PERF notes / README). Pass "fp32" to pin exact scores.
"""

from __future__ import annotations

import functools
import time
from pathlib import Path
from typing import Any

import torch

NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")
PROBE_MAX_SLOWDOWN = 1.5
_NAMES = {"fp32": torch.float32, "float32": torch.float32, "bf16": torch.bfloat16, "bfloat16": torch.bfloat16}
DTYPE_CHOICES = ("auto", "fp32", "bf16")


def parse_cpuinfo(text: str) -> dict[str, Any]:
    """Flags (a set, from the first `flags` line) and model name of a /proc/cpuinfo text."""
    flags: set[str] = set()
    model = None
    for line in text.splitlines():
        key, sep, value = line.partition(":")
        if not sep:
            continue
        key = key.strip().lower()
        if key == "flags" and not flags:
            flags = set(value.split())
        elif key == "model name" and model is None:
            model = value.strip()
    return {"flags": flags, "model_name": model}


def native_bf16_flags(flags: set[str] | frozenset[str]) -> list[str]:
    """The native-bf16 flags among `flags` (empty: no native bf16)."""
    return [f for f in NATIVE_BF16_FLAGS if f in flags]


def _read_cpuinfo(path: str | Path = "/proc/cpuinfo") -> str | None:
    try:
        return Path(path).read_text()
    except OSError:
        return None


def cpu_model_name() -> str:
    """The CPU's model name (as `lscpu` prints it), from /proc/cpuinfo; "unknown" elsewhere."""
    return parse_cpuinfo(_read_cpuinfo() or "")["model_name"] or "unknown"


def probe_bf16_slowdown(n: int = 256, repeats: int = 5) -> float:
    """Time of an n x n bf16 matmul over the fp32 one (best of `repeats` each; about 1 on native-bf16 CPUs)."""
    a32, b32 = torch.randn(n, n), torch.randn(n, n)
    a16, b16 = a32.bfloat16(), b32.bfloat16()

    def best(a: torch.Tensor, b: torch.Tensor) -> float:
        a @ b
        times = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            a @ b
            times.append(time.perf_counter() - t0)
        return min(times)

    return best(a16, b16) / max(best(a32, b32), 1e-9)


@functools.lru_cache(maxsize=None)
def cpu_has_native_bf16() -> bool:
    """True where the CPU runs bf16 matmuls natively: the /proc/cpuinfo flags, else a timed probe."""
    text = _read_cpuinfo()
    if text is not None:
        info = parse_cpuinfo(text)
        if info["flags"]:
            return bool(native_bf16_flags(info["flags"]))
    return probe_bf16_slowdown() <= PROBE_MAX_SLOWDOWN


def _device_type(device: str | torch.device | None) -> str:
    if device is None:
        return "cpu"
    return torch.device(device).type


def resolve_dtype(dtype: str | torch.dtype | None, device: str | torch.device | None = None) -> torch.dtype:
    """"auto" (or None) / "fp32" / "float32" / "bf16" / "bfloat16" / torch.float32 / torch.bfloat16 -> a torch dtype.

    "auto": bf16 on CUDA with bf16 support and on CPUs with native bf16 (`cpu_has_native_bf16`), else fp32.
    """
    if isinstance(dtype, torch.dtype):
        if dtype not in (torch.float32, torch.bfloat16):
            raise ValueError(f"PRM dtype must be torch.float32 or torch.bfloat16, got {dtype}")
        return dtype
    if dtype is None:
        dtype = "auto"
    if not isinstance(dtype, str):
        raise ValueError(f"PRM dtype must be a str or torch.dtype, got {type(dtype).__name__}")
    name = dtype.strip().lower()
    if name in _NAMES:
        return _NAMES[name]
    if name != "auto":
        raise ValueError(f"unknown PRM dtype {dtype!r}; expected one of 'auto', 'fp32' ('float32'), "
                         f"'bf16' ('bfloat16')")
    if _device_type(device) == "cuda":
        return torch.bfloat16 if torch.cuda.is_available() and torch.cuda.is_bf16_supported() else torch.float32
    if _device_type(device) == "cpu":
        return torch.bfloat16 if cpu_has_native_bf16() else torch.float32
    return torch.float32


def check_dtype_name(dtype: str | torch.dtype | None) -> None:
    """Raise ValueError for a dtype `resolve_dtype` would refuse, without resolving "auto" (no probe)."""
    if isinstance(dtype, str) and dtype.strip().lower() == "auto" or dtype is None:
        return
    resolve_dtype(dtype, "cpu")


def dtype_name(dtype: torch.dtype) -> str:
    return {torch.float32: "fp32", torch.bfloat16: "bf16"}.get(dtype, str(dtype))


def describe_cpu(dtype: str | torch.dtype | None = "auto", device: str | torch.device | None = None) -> dict[str, Any]:
    """What decided the dtype, JSON-ready: capability, native-bf16 flags found, CPU model, the dtype chosen."""
    text = _read_cpuinfo()
    info = parse_cpuinfo(text) if text is not None else {"flags": set(), "model_name": None}
    return {
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "cpu_model_name": info["model_name"],
        "cpuinfo_readable": bool(info["flags"]),
        "native_bf16_flags": native_bf16_flags(info["flags"]),
        "cpu_has_native_bf16": cpu_has_native_bf16(),
        "dtype_requested": dtype if isinstance(dtype, str) or dtype is None else dtype_name(dtype),
        "dtype_chosen": dtype_name(resolve_dtype(dtype, device)),
        "device": str(device) if device is not None else "cpu",
    }
