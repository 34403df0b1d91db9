"""One precision rule for every stage that computes (embed, train, evaluate, score, shaping).

Two functions apply it, and are the only places it is decided:

* the image encoder's (:func:`resolve_encoder_numerics`): ``auto`` (the default everywhere) runs the surrogate
  encoder (``weights="random"``) on a CPU in ONNX Runtime dynamic int8 (:mod:`.fast_inference`) when
  ``onnxruntime`` imports (the ``fast`` extra) and the CPU has no AMX: measured at the RL configuration
  (``benchmarks/results/encoder_floor/``) 0.51-0.59x of float32 eager's time on an AVX2-only CPU and 0.23-0.24x on
  one with AVX512-VNNI and AVX512-BF16, where bf16 autocast took 0.43-0.45x. Otherwise it runs bfloat16 autocast
  where the device runs it natively (CUDA; CPUs with AVX512-BF16 or AMX: on AMX bf16 stays first, int8 against it
  is unmeasured), else float32. Real DINOv3/DINOv2 weights never get int8 from ``auto``: trained ViTs have
  activation outliers random weights lack, and int8 has been checked only on the surrogate (and a stress copy of
  it) so far; ``precision="int8"`` opts them in. On a CPU without native bf16, autocast emulates it and is 2-3.4x
  *slower* than float32 for a ViT-S forward (``benchmarks/bench_precision.py``).
* a head's (:func:`resolve_precision`): ``auto`` is bf16 where native, else fp32; int8 is the encoder's only, so
  for a head it means fp32.

``bf16``, ``fp32`` and ``int8`` force one; ``fp32`` is the exact float32 eager path (today's tokens). The CPU and
``onnxruntime`` are probed once per process; what a stage ran in is recorded (feature caches: ``precision`` and,
for int8, ``encoder_path``; reports: ``precision``; heads trained on a cache: ``metadata.embedding_precision``).

Example:
    >>> import torch  # torch off the import path: registration (import rewarding_dino_gym) imports this module
    >>> resolve_precision("fp32", torch.device("cpu")), resolve_precision("bf16", torch.device("cpu"))
    ('fp32', 'bf16')
    >>> resolve_precision("auto", torch.device("cpu")) == ("bf16" if cpu_has_fast_bf16() else "fp32")
    True
    >>> resolve_precision("int8", "cpu"), resolve_encoder_numerics("fp32", "cpu", "random")
    ('fp32', 'fp32')
    >>> resolve_encoder_numerics("auto", "cpu", "hub") == resolve_precision("auto", "cpu")  # real weights: no int8
    True
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from functools import cache
from typing import Any, Literal, get_args

Precision = Literal["auto", "bf16", "fp32", "int8"]
PRECISIONS: tuple[str, ...] = get_args(Precision)
#: what an image encoder can run in (:func:`resolve_encoder_numerics`); old records without one read as fp32
ENCODER_NUMERICS: tuple[str, ...] = ("fp32", "bf16", "int8")
#: the optional extra that brings the int8 path's libraries
FAST_EXTRA = "pip install 'rewarding_dino_gym[fast]'"


# oneDNN ISAs with native bf16 dot products (DNNL_MAX_CPU_ISA names); a cap below them means emulated bf16.
NATIVE_BF16_ISAS = ("AVX512_CORE_BF16", "AVX512_CORE_FP16", "AVX512_CORE_AMX", "AVX512_CORE_AMX_FP16", "AVX10_1_512",
                    "AVX10_1_512_AMX", "AVX10_1_512_AMX_FP16", "AVX10_2_512", "AVX10_2_512_AMX_2", "ALL")


def cpuinfo() -> str:
    """``/proc/cpuinfo``'s text, or ``""`` where there is none (not Linux); the file is closed again (an open file
    left to the garbage collector is a ``ResourceWarning`` in the user's process).

    Returns:
        The text.
    """
    try:
        with open("/proc/cpuinfo") as f:
            return f.read()
    except OSError:
        return ""


def isa_caps_allow_native_bf16(environ: dict[str, str] | None = None) -> bool:
    """Whether the ISA caps of an environment leave native bf16 possible.

    They do not when ``DNNL_MAX_CPU_ISA`` caps oneDNN below its bf16 ISAs, or ``ATEN_CPU_CAPABILITY`` caps ATen to
    ``default``/``avx2``: then bf16 runs emulated even on a CPU that has it (the way to feel a CPU without it).

    Args:
        environ: the environment to read; None: ``os.environ``.

    Returns:
        False when a cap rules native bf16 out, else True.

    Example:
        >>> isa_caps_allow_native_bf16({"DNNL_MAX_CPU_ISA": "AVX2"}), isa_caps_allow_native_bf16({})
        (False, True)
    """
    env = os.environ if environ is None else environ
    dnnl = env.get("DNNL_MAX_CPU_ISA", "").strip().upper()
    aten = env.get("ATEN_CPU_CAPABILITY", "").strip().lower()
    return (not dnnl or dnnl in NATIVE_BF16_ISAS) and aten not in ("default", "avx2")


@cache
def cpu_has_fast_bf16() -> bool:
    """Whether this CPU runs bfloat16 matmuls natively (AVX512-BF16 or AMX, not capped off), probed once.

    oneDNN's own probe says whether it will use bf16 kernels at all; the CPU flags then say whether they are native
    or emulated, and the ISA caps (:func:`isa_caps_allow_native_bf16`) whether this process may use them.

    Returns:
        True when bf16 is native here and not capped off.
    """
    import torch  # torch off the import path: registration (import rewarding_dino_gym) imports this module

    if not isa_caps_allow_native_bf16():
        return False
    try:
        if torch.ops.mkldnn._is_mkldnn_bf16_supported():
            flags = cpuinfo()
            return not flags or any(f in flags for f in ("avx512_bf16", "amx_bf16"))
    except (AttributeError, RuntimeError):
        pass
    return False


def amx_usable(flags: str, environ: dict[str, str] | None = None) -> bool:
    """Whether CPU flags and an environment's ISA caps leave oneDNN its AMX bf16 kernels.

    Args:
        flags: the CPU's flags (``/proc/cpuinfo``'s text will do).
        environ: the environment to read; None: ``os.environ``.

    Returns:
        True when ``amx_bf16`` is among the flags and ``DNNL_MAX_CPU_ISA`` is unset, ``ALL`` or an AMX ISA.

    Example:
        >>> amx_usable("avx512_bf16 amx_bf16", {}), amx_usable("avx512_bf16 amx_bf16", {"DNNL_MAX_CPU_ISA": "AVX2"})
        (True, False)
    """
    env = os.environ if environ is None else environ
    dnnl = env.get("DNNL_MAX_CPU_ISA", "").strip().upper()
    return "amx_bf16" in flags.split() and (not dnnl or dnnl == "ALL" or "AMX" in dnnl)


@cache
def cpu_has_amx() -> bool:
    """Whether this CPU runs bf16 on AMX tiles (:func:`amx_usable`, with native bf16 not capped off), probed once.

    Returns:
        True on an AMX CPU whose caps leave AMX on.
    """
    return cpu_has_fast_bf16() and amx_usable(cpuinfo())


def check_precision(precision: str) -> str:
    """Check a precision name.

    Args:
        precision: ``auto``, ``bf16``, ``fp32`` or ``int8``.

    Returns:
        ``precision``, unchanged.

    Raises:
        ValueError: it is none of :data:`PRECISIONS`.
    """
    if precision not in PRECISIONS:
        raise ValueError(f"unknown precision {precision!r}; use one of {PRECISIONS} (auto: int8 for the surrogate "
                         "encoder on a CPU with onnxruntime and no AMX, else bf16 where native, else fp32)")
    return precision


def _device_kind(device: Any) -> str:
    return str(getattr(device, "type", str(device).split(":")[0]))


def resolve_precision(precision: str, device: Any) -> str:
    """What a precision means for a head (training, scoring) on a device; the image encoder's is
    :func:`resolve_encoder_numerics`.

    Args:
        precision: ``auto`` (bf16 on CUDA and on CPUs with native bf16, else fp32), ``bf16``, ``fp32``, or ``int8``
            (the encoder's only: a head computes in fp32).
        device: a ``torch.device`` or its name (``"cpu"``, ``"cuda:0"``).

    Returns:
        ``"bf16"`` or ``"fp32"``.

    Raises:
        ValueError: an unknown precision.
    """
    check_precision(precision)
    if precision == "int8":
        return "fp32"
    if precision != "auto":
        return precision
    kind = _device_kind(device)
    return "bf16" if kind == "cuda" or (kind == "cpu" and cpu_has_fast_bf16()) else "fp32"


@cache
def int8_available() -> bool:
    """Whether the int8 encoder path can run here: ``onnxruntime`` imports, and ``onnx`` and ``onnxscript`` (the
    export's) are installed (the ``fast`` extra); probed once per process.

    Returns:
        True when all three are there.
    """
    try:
        import onnxruntime  # noqa: F401  (optional: the fast extra)
    except Exception:  # ImportError, or a broken wheel that fails to load its library
        return False
    return all(importlib.util.find_spec(m) is not None for m in ("onnx", "onnxscript"))


def resolve_encoder_numerics(precision: str, device: Any, weights: str | os.PathLike | None) -> str:
    """What the image encoder runs in: the one place this is decided (embedding, scoring, shaping, evaluation).

    Args:
        precision: ``auto``: on a CPU, ``int8`` when :func:`int8_available`, the weights are the surrogate
            (``"random"``) and the CPU has no AMX (:func:`cpu_has_amx`); else bf16 where the device runs it
            natively (CUDA, CPUs with AVX512-BF16/AMX), else ``fp32``. Real weights never get int8 from ``auto``
            until a real-weights head has been checked in int8 (trained ViTs have activation outliers the
            surrogate lacks). ``bf16``, ``fp32`` (float32 eager: exact tokens) and ``int8`` (ONNX Runtime dynamic
            int8, :mod:`.fast_inference`) force one.
        device: a ``torch.device`` or its name.
        weights: the encoder's weights source (``"random"``: the surrogate; a file, ``hub``, ...).

    Returns:
        ``"bf16"``, ``"int8"`` or ``"fp32"``.

    Raises:
        ValueError: an unknown precision, or ``int8`` asked for on a device that is not a CPU or without the
            ``fast`` extra (the message names the fix).
    """
    check_precision(precision)
    kind = _device_kind(device)
    if precision == "int8":
        if kind != "cpu":
            raise ValueError(f"precision 'int8' is a CPU path (ONNX Runtime), not for device {str(device)!r}: use "
                             "precision='bf16' or 'fp32' there, or device='cpu'")
        if not int8_available():
            raise ValueError(f"precision 'int8' needs onnxruntime, onnx and onnxscript: {FAST_EXTRA} "
                             "(or use precision='fp32')")
        return "int8"
    if precision != "auto":
        return precision
    surrogate = weights is not None and str(weights) == "random"
    # int8 before native bf16 on CPUs without AMX: faster there (module docstring); on AMX, bf16 is kept (unmeasured)
    if kind == "cpu" and surrogate and int8_available() and not cpu_has_amx():
        return "int8"
    return resolve_precision("auto", device)


def uses_bf16(precision: str, device: Any) -> bool:
    """Whether a precision runs bf16 autocast on a device.

    Args:
        precision: ``auto``, ``bf16``, ``fp32`` or ``int8``.
        device: a ``torch.device`` or its name.

    Returns:
        True when :func:`resolve_precision` says ``bf16`` (bf16 there is the same for a head and an encoder).

    Raises:
        ValueError: an unknown precision.
    """
    return resolve_precision(precision, device) == "bf16"


def cache_precision(meta: dict[str, Any]) -> str:
    """What a feature cache's tokens were computed in.

    Args:
        meta: the cache's ``cache.json``.

    Returns:
        ``fp32``, ``bf16`` or ``int8``; a cache from before the precision rule records only ``bf16`` (a bool), one
        from before that nothing: fp32.

    Example:
        >>> cache_precision({"precision": "int8"}), cache_precision({"bf16": True}), cache_precision({})
        ('int8', 'bf16', 'fp32')
    """
    return str(meta.get("precision") or ("bf16" if meta.get("bf16") else "fp32"))


def check_cache_precision(cache: Any, precision: str) -> None:
    """Refuse a cache whose tokens were computed in another precision than one asked for by name.

    Args:
        cache: the cache (a :class:`~rewarding_dino_gym.features.embed.FeatureCache`: ``root``, ``precision``).
        precision: a :mod:`.precision` name; ``auto`` takes the cache as it is (its precision is reported).

    Raises:
        ValueError: ``precision`` names another precision than the cache's (the message names both and the fix).
    """
    check_precision(precision)
    if precision != "auto" and cache.precision != precision:
        raise ValueError(f"feature cache {cache.root} holds {cache.precision} tokens, but precision={precision!r} "
                         f"asks for {precision} tokens: embed into another --features/--out in {precision}, or "
                         f"pass --precision {cache.precision} (or auto) to use this cache")


# the three libraries in torch that pick their kernels by CPU, and the variable that caps each (AVX2-only emulation:
# ATEN_CPU_CAPABILITY=avx2 DNNL_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2)
ISA_CAPS = ("ATEN_CPU_CAPABILITY", "DNNL_MAX_CPU_ISA", "MKL_ENABLE_INSTRUCTIONS")
CPU_FLAGS = ("avx2", "fma", "avx512f", "avx512_vnni", "avx_vnni", "avx512_bf16", "amx_bf16")

_LIBRARY_PROBE = """
import torch  # torch off the import path: registration (import rewarding_dino_gym) imports this module
torch.nn.Conv2d(64, 64, 3)(torch.randn(4, 64, 32, 32))  # a convolution large enough for oneDNN
torch.randn(64, 64) @ torch.randn(64, 64)  # an SGEMM through MKL
"""


def library_isas() -> dict[str, str]:
    """What oneDNN and MKL report they run on in a fresh process with this environment (their verbose modes).

    Returns:
        ``{"onednn": ISA, "mkl": version and processors}``; ``"not reported"`` for one that printed nothing,
        ``"probe failed (...)"`` when the subprocess could not run or took over 120 s.
    """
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
    it).

    Args:
        probe_libraries: also ask oneDNN and MKL (:func:`library_isas`: a subprocess, seconds).

    Returns:
        ``cpu``, ``flags``, ``caps``, ``aten``, ``threads``, ``native_bf16``, ``precision_auto`` (a head's),
        ``encoder_auto`` (the surrogate encoder's; real weights get ``precision_auto``), and ``onednn``, ``mkl``
        when probed; each a string.
    """
    import torch  # torch off the import path: registration (import rewarding_dino_gym) imports this module

    info = cpuinfo()
    model = re.search(r"model name\s*:\s*(.+)", info)
    listed = re.search(r"^flags\s*:\s*(.+)$", info, re.M)
    flags = set(listed.group(1).split()) if listed else set()
    d = {"cpu": f"{model.group(1).strip() if model else 'unknown'} x{os.cpu_count()}",
         "flags": " ".join(f for f in CPU_FLAGS if f in flags) or "none of " + " ".join(CPU_FLAGS),
         "caps": " ".join(f"{k}={os.environ[k]}" for k in ISA_CAPS if k in os.environ) or "none",
         "aten": torch.backends.cpu.get_cpu_capability(), "threads": str(torch.get_num_threads()),
         "native_bf16": str(cpu_has_fast_bf16()), "precision_auto": resolve_precision("auto", "cpu"),
         "encoder_auto": resolve_encoder_numerics("auto", "cpu", "random")}
    return {**d, **(library_isas() if probe_libraries else {})}


def cpu_kind_line(probe_libraries: bool = True) -> str:
    """:func:`describe_cpu` in one line, as CI's log and the benchmarks print it.

    Args:
        probe_libraries: also ask oneDNN and MKL (a subprocess).

    Returns:
        ``"CPU kind: cpu ...; flags ...; ..."``.

    Example:
        >>> cpu_kind_line(probe_libraries=False).startswith("CPU kind: cpu ")
        True
    """
    return "CPU kind: " + "; ".join(f"{k} {v}" for k, v in describe_cpu(probe_libraries).items())
