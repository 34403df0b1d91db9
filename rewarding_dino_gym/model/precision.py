"""One precision rule for every stage that computes (embed, train, evaluate, score, shaping).

``auto`` (the default everywhere) runs bfloat16 autocast where the device runs it natively (CUDA; CPUs with
AVX512-BF16 or AMX) and float32 elsewhere: on a CPU without native bf16, autocast emulates it and is 2-3.4x
*slower* than float32 for a ViT-S forward (``benchmarks/bench_precision.py`` measures both here and under an
emulated such CPU). ``bf16`` and ``fp32`` force one. The CPU is probed once per process; what a stage
ran in is recorded (feature caches: ``precision``; reports: ``precision``).

Example:
    >>> import torch  # torch off the import path: registration (import rewarding_dino_gym) imports this module
    >>> resolve_precision("fp32", torch.device("cpu")), resolve_precision("bf16", torch.device("cpu"))
    ('fp32', 'bf16')
    >>> resolve_precision("auto", torch.device("cpu")) == ("bf16" if cpu_has_fast_bf16() else "fp32")
    True
"""

from __future__ import annotations

import os
import re
import subprocess
import sys
from functools import cache
from typing import Any, Literal, get_args

Precision = Literal["auto", "bf16", "fp32"]
Precision = Literal["auto", "bf16", "fp32"]
PRECISIONS: tuple[str, ...] = get_args(Precision)


# oneDNN ISAs with native bf16 dot products (DNNL_MAX_CPU_ISA names); a cap below them means emulated bf16.
NATIVE_BF16_ISAS = ("AVX512_CORE_BF16", "AVX512_CORE_FP16", "AVX512_CORE_AMX", "AVX512_CORE_AMX_FP16", "AVX10_1_512",
                    "AVX10_1_512_AMX", "AVX10_1_512_AMX_FP16", "AVX10_2_512", "AVX10_2_512_AMX_2", "ALL")


def isa_caps_allow_native_bf16(environ: dict[str, str] | None = None) -> bool:
    """False when ``DNNL_MAX_CPU_ISA`` caps oneDNN below its bf16 ISAs, or ``ATEN_CPU_CAPABILITY`` caps ATen to
    ``default``/``avx2``: then bf16 runs emulated even on a CPU that has it (the way to feel a CPU without it)."""
    env = os.environ if environ is None else environ
    dnnl = env.get("DNNL_MAX_CPU_ISA", "").strip().upper()
    aten = env.get("ATEN_CPU_CAPABILITY", "").strip().lower()
    return (not dnnl or dnnl in NATIVE_BF16_ISAS) and aten not in ("default", "avx2")


@cache
def cpu_has_fast_bf16() -> bool:
    """Whether this CPU runs bfloat16 matmuls natively (AVX512-BF16 or AMX, not capped off), probed once.

    oneDNN's own probe says whether it will use bf16 kernels at all; the CPU flags then say whether they are native
    or emulated, and the ISA caps (:func:`isa_caps_allow_native_bf16`) whether this process may use them.
    """
    import torch  # torch off the import path: registration (import rewarding_dino_gym) imports this module

    if not isa_caps_allow_native_bf16():
        return False
    try:
        if torch.ops.mkldnn._is_mkldnn_bf16_supported():
            flags = open("/proc/cpuinfo").read() if os.path.exists("/proc/cpuinfo") else ""
            return not flags or any(f in flags for f in ("avx512_bf16", "amx_bf16"))
    except (AttributeError, RuntimeError):
        pass
    return False


def check_precision(precision: str) -> str:
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; use one of {PRECISIONS} (auto: bf16 where native)")
    return precision


def resolve_precision(precision: str, device: Any) -> str:
    """``"bf16"`` or ``"fp32"``: what ``precision`` means on ``device`` (a ``torch.device`` or its name)."""
    check_precision(precision)
    if precision != "auto":
        return precision
    kind = getattr(device, "type", str(device).split(":")[0])
    return "bf16" if kind == "cuda" or (kind == "cpu" and cpu_has_fast_bf16()) else "fp32"


def uses_bf16(precision: str, device: Any) -> bool:
    return resolve_precision(precision, device) == "bf16"


# the three libraries in torch that pick their kernels by CPU, and the variable that caps each (AVX2-only emulation:
# ATEN_CPU_CAPABILITY=avx2 DNNL_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2)
ISA_CAPS = ("ATEN_CPU_CAPABILITY", "DNNL_MAX_CPU_ISA", "MKL_ENABLE_INSTRUCTIONS")
CPU_FLAGS = ("avx2", "fma", "avx512f", "avx512_bf16", "amx_bf16")

_LIBRARY_PROBE = """
import torch  # torch off the import path: registration (import rewarding_dino_gym) imports this module
torch.nn.Conv2d(64, 64, 3)(torch.randn(4, 64, 32, 32))  # a convolution large enough for oneDNN
torch.randn(64, 64) @ torch.randn(64, 64)  # an SGEMM through MKL
"""


def library_isas() -> dict[str, str]:
    """What oneDNN and MKL report they run on in a fresh process with this environment (their verbose modes)."""
    env = {**os.environ, "ONEDNN_VERBOSE": "1", "MKL_VERBOSE": "1"}
    try:
        out = subprocess.run([sys.executable, "-c", _LIBRARY_PROBE], env=env, capture_output=True, text=True,
                             timeout=120).stdout
    except (OSError, subprocess.TimeoutExpired) as e:
        return {"onednn": f"probe failed ({e})", "mkl": f"probe failed ({e})"}
    dnnl = re.search(r"onednn_verbose,.*isa:(.+)", out)
    mkl = re.search(r"MKL_VERBOSE (oneMKL|Intel\(R\) MKL) ([^\n]*?) for ([^\n]*?processors)", out)
    return {"onednn": dnnl.group(1).strip() if dnnl else "not reported",
            "mkl": f"{mkl.group(2)} for {mkl.group(3)}" if mkl else "not reported"}


def describe_cpu(probe_libraries: bool = True) -> dict[str, str]:
    """The CPU kind a run measured: the CPU and its vector flags, the ISA caps set, what ATen, oneDNN and MKL use,
    and what ``precision="auto"`` picks. :func:`cpu_kind_line` is it in one line (CI's log and the benchmarks print
    it)."""
    import torch  # torch off the import path: registration (import rewarding_dino_gym) imports this module

    info = open("/proc/cpuinfo").read() if os.path.exists("/proc/cpuinfo") else ""
    model = re.search(r"model name\s*:\s*(.+)", info)
    listed = re.search(r"^flags\s*:\s*(.+)$", info, re.M)
    flags = set(listed.group(1).split()) if listed else set()
    d = {"cpu": f"{model.group(1).strip() if model else 'unknown'} x{os.cpu_count()}",
         "flags": " ".join(f for f in CPU_FLAGS if f in flags) or "none of " + " ".join(CPU_FLAGS),
         "caps": " ".join(f"{k}={os.environ[k]}" for k in ISA_CAPS if k in os.environ) or "none",
         "aten": torch.backends.cpu.get_cpu_capability(), "threads": str(torch.get_num_threads()),
         "native_bf16": str(cpu_has_fast_bf16()), "precision_auto": resolve_precision("auto", "cpu")}
    return {**d, **(library_isas() if probe_libraries else {})}


def cpu_kind_line(probe_libraries: bool = True) -> str:
    return "CPU kind: " + "; ".join(f"{k} {v}" for k, v in describe_cpu(probe_libraries).items())
