"""The encoder's CPU floor: every inference path of the frozen ViT, its speed, its error and its distance from the
core's FMA peak, in one run (encoder issue, item 3).

``speed`` (the default) times, per frame, today's fp32 eager ``ImageEncoder`` against every other path at the RL
configuration (64 px, 4 blocks, batches 8 and 16, 1 and 2 threads) and at 224 px / 12 blocks (batches 1 and 8):
the variants are timed interleaved round-robin (each round calls every variant once, in rotated order; the
median over rounds is reported), so background load hits every variant alike. Every variant starts from the same
uint8 frames (real Meta-World renders) and includes the same preprocessing. Errors are against fp32 eager tokens,
on the surrogate as shipped and on a *stress* copy with the layer-scales set to 1: the surrogate's random init has
layer-scale 1e-5, so its blocks move the tokens by ~2e-6 (relative) and hide any error made inside them; trained
DINOv3 weights do not. GFLOP/s come from an analytic FLOP count (patch embedding, the blocks' qkv/proj/MLP GEMMs and
attention) and stand beside the core's FMA peak (nominal clock) and a measured large-GEMM peak (float32 and int8,
timed in the same rounds). A per-op table (torch profiler, ONNX Runtime profiler) says where the time goes.

``quality`` scores a collected evaluation set with a shipped head from each path's tokens and reports pairwise
accuracy and Kendall tau against fp32 eager (requirement: unchanged within 0.005 accuracy).

Usage:
  python benchmarks/bench_encoder_floor.py [--quick] [--out benchmarks/results/encoder_floor] [--tag native]
  ATEN_CPU_CAPABILITY=avx2 DNNL_MAX_CPU_ISA=AVX2 MKL_ENABLE_INSTRUCTIONS=AVX2 \\
      python benchmarks/bench_encoder_floor.py --tag avx2_caps
  python benchmarks/bench_encoder_floor.py quality --dataset DATA --head rdino-surrogate-v2-s16d4-64m02-24task
(``rdino collect`` makes DATA; the head's render settings must match.) Needs onnxruntime, onnx, onnxscript;
openvino and zentorch are timed when installed.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import hashlib
import json
import os
import re
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).parent))
from common import machine, table  # noqa: E402

from rewarding_dino_gym.model import fast_inference as fi  # noqa: E402
from rewarding_dino_gym.model.encoders import ImageEncoder, weights_fingerprint  # noqa: E402
from rewarding_dino_gym.model.precision import ISA_CAPS, cpu_kind_line  # noqa: E402

Tokens = Callable[[np.ndarray], torch.Tensor]
RL_SPEC = {"size": 64, "depth": 4, "batches": (8, 16), "mesh_keep": 0.2, "compile_threads": (1, 2)}
FULL_SPEC = {"size": 224, "depth": 12, "batches": (1, 8), "mesh_keep": 1.0, "compile_threads": (1,)}
COMPILED = ("inductor", "inductor-freezing", "zentorch")


# ------------------------------------------------------------------------------------------------ FLOPs, peak
def encoder_flops(model: torch.nn.Module, size: int) -> dict[str, float]:
    """Multiply-adds x 2 per frame, by op class: patch embedding (a GEMM of the 16x16x3 patches), the blocks'
    Linear GEMMs (qkv, proj, MLP fc1/fc2 over all tokens, prefix tokens included) and attention (QK^T and AV)."""
    patch = int(model.patch_embed.patch_size[0])
    d, depth = int(model.embed_dim), len(model.blocks)
    hidden = int(model.blocks[0].mlp.fc1.out_features)
    p = (size // patch) ** 2
    t = p + int(model.num_prefix_tokens)
    out = {"patch_embed": 2.0 * p * 3 * patch * patch * d,
           "linear": depth * 2.0 * t * d * (3 * d + d + 2 * hidden),
           "attention": depth * 2.0 * 2 * t * t * d}
    return {**out, "total": sum(out.values())}


def nominal_peak_gflops() -> dict[str, float]:
    """AVX2 FMA peak of one core: 2 FMA units x 8 float32 lanes x 2 flops x the clock /proc/cpuinfo states
    (the base clock a VM sees; boost can exceed it, which the measured GEMM peak shows)."""
    text = Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").exists() else ""
    mhz = [float(m) for m in re.findall(r"cpu MHz\s*:\s*([\d.]+)", text)]
    clock = max(mhz) / 1e3 if mhz else float("nan")
    return {"clock_ghz": clock, "fp32_fma_per_core": 2 * 8 * 2 * clock}


def sgemm_probe(n: int = 1024) -> tuple[Callable[[], object], float]:
    a, b = torch.randn(n, n), torch.randn(n, n)
    return (lambda: a @ b), 2.0 * n**3


def int8_gemm_probe(work: Path, threads: int, n: int = 1024) -> tuple[Callable[[], object], float]:
    """ONNX Runtime's dynamic-int8 MatMul (the ort-int8 recipe) on an n x n x n GEMM: the int8 practical peak."""
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    src, dst = work / f"gemm{n}.onnx", work / f"gemm{n}_int8.onnx"
    if not dst.is_file():
        w = numpy_helper.from_array(np.random.default_rng(0).standard_normal((n, n)).astype(np.float32), "w")
        g = helper.make_graph([helper.make_node("MatMul", ["x", "w"], ["y"])], "gemm",
                              [helper.make_tensor_value_info("x", TensorProto.FLOAT, [n, n])],
                              [helper.make_tensor_value_info("y", TensorProto.FLOAT, [n, n])], [w])
        onnx.save(helper.make_model(g, opset_imports=[helper.make_opsetid("", fi.OPSET)]), src)
        fi.quantize_int8(src, dst)
    sess = fi.ort_session(dst, threads)
    x = np.random.default_rng(1).standard_normal((n, n)).astype(np.float32)
    return (lambda: sess.run(None, {"x": x})), 2.0 * n**3


# ------------------------------------------------------------------------------------------------ variants
@dataclass
class Ctx:
    """What a variant is built from: one timm model (the surrogate or its stress copy) and the run's settings."""

    model: torch.nn.Module
    npt: int
    fingerprint: str
    preprocess: Callable[[np.ndarray], torch.Tensor]
    threads: int
    batch: int
    work: Path
    calib: np.ndarray  # real frames for static quantisation (uint8 N, H, W, 3)
    notes: dict[str, str] = field(default_factory=dict)


def _torch_tokens(ctx: Ctx, module: Callable[[torch.Tensor], torch.Tensor]) -> Tokens:
    def run(images: np.ndarray) -> torch.Tensor:
        with torch.inference_mode():
            return module(ctx.preprocess(images))[:, ctx.npt :]

    return run


def build_eager(ctx: Ctx) -> Tokens:
    return _torch_tokens(ctx, ctx.model.forward_features)


def build_eager_bf16(ctx: Ctx) -> Tokens:
    """ImageEncoder's ``precision="bf16"``: the timm forward under bfloat16 autocast (what ``auto`` ran on CPUs with
    native bf16 before int8 was measured against it). Built only where bf16 is native: emulated, it is 2-3.4x slower
    than fp32 (``bench_precision.py``) and would only lengthen the run."""
    from rewarding_dino_gym.model.precision import cpu_has_fast_bf16

    if not cpu_has_fast_bf16():
        raise RuntimeError("no native bf16 on this CPU (or capped off)")

    def forward(x: torch.Tensor) -> torch.Tensor:
        with torch.autocast("cpu", dtype=torch.bfloat16):
            return ctx.model.forward_features(x).float()

    return _torch_tokens(ctx, forward)


def build_eager_one_thread(ctx: Ctx) -> Tokens:
    """Eager on one thread inside a cell of more: whether the extra threads pay under this machine's load."""
    if ctx.threads == 1:
        raise RuntimeError("only in cells with more than one thread")
    eager = build_eager(ctx)

    def run(images: np.ndarray) -> torch.Tensor:
        before = torch.get_num_threads()
        torch.set_num_threads(1)
        try:
            return eager(images)
        finally:
            torch.set_num_threads(before)

    return run


def build_eager_math_attention(ctx: Ctx) -> Tokens:
    """timm's attention without F.scaled_dot_product_attention (fused_attn off): what the fused kernel saves."""
    m = copy.deepcopy(ctx.model)
    for blk in m.blocks:
        blk.attn.fused_attn = False
    return _torch_tokens(ctx, m.forward_features)


class PackedLinear(torch.nn.Module):
    """nn.Linear through MKL's packed SGEMM (weights packed once for ``rows`` input rows, as inductor's freezing
    does); other row counts fall back to F.linear."""

    def __init__(self, lin: torch.nn.Linear, rows: int) -> None:
        super().__init__()
        self.w, self.b, self.rows = lin.weight.detach(), None if lin.bias is None else lin.bias.detach(), rows
        self.packed = torch.ops.mkl._mkl_reorder_linear_weight(self.w, rows)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x2 = x.reshape(-1, x.shape[-1])
        if x2.shape[0] != self.rows:
            return torch.nn.functional.linear(x, self.w, self.b)
        return torch.ops.mkl._mkl_linear(x2, self.packed, self.w, self.b, self.rows).reshape(*x.shape[:-1], -1)


def build_mkl_packed(ctx: Ctx) -> Tokens:
    m = copy.deepcopy(ctx.model)
    rows = ctx.batch * (ctx.npt + (m.patch_embed.img_size[0] // m.patch_embed.patch_size[0]) ** 2)
    for mod in list(m.modules()):
        for name, child in list(mod.named_children()):
            if isinstance(child, torch.nn.Linear):
                setattr(mod, name, PackedLinear(child, rows))
    return _torch_tokens(ctx, m.forward_features)


def build_jit_freeze(ctx: Ctx) -> Tokens:
    """torch.jit.trace + freeze + optimize_for_inference (oneDNN/MKL weight prepacking, op folding)."""
    x = ctx.preprocess(ctx.calib[: ctx.batch])
    mod = fi.PatchTokens(copy.deepcopy(ctx.model), 0).eval()
    with torch.no_grad(), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        jm = torch.jit.optimize_for_inference(torch.jit.freeze(torch.jit.trace(mod, (x,))))
    return _torch_tokens(ctx, jm)


def _compiled(ctx: Ctx, backend: str, freezing: bool = False) -> Tokens:
    import torch._dynamo
    import torch._inductor.config as ic

    torch._dynamo.reset()
    ic.fx_graph_cache = False  # cold compile times, not a cached graph
    ic.freezing = freezing
    mod = fi.PatchTokens(copy.deepcopy(ctx.model), 0).eval()
    fn = torch.compile(mod, backend=backend, dynamic=False)
    x = ctx.preprocess(ctx.calib[: ctx.batch])
    t = time.perf_counter()
    with torch.inference_mode():
        fn(x)
    ctx.notes["compile_s"] = f"{time.perf_counter() - t:.1f}"
    ic.freezing = False
    return _torch_tokens(ctx, fn)


def build_inductor(ctx: Ctx) -> Tokens:
    return _compiled(ctx, "inductor")


def build_inductor_freezing(ctx: Ctx) -> Tokens:
    return _compiled(ctx, "inductor", freezing=True)


def build_zentorch(ctx: Ctx) -> Tokens:
    import zentorch  # noqa: F401  (registers the backend)

    return _compiled(ctx, "zentorch")


def build_ao_dynamic(ctx: Ctx) -> Tokens:
    """torch.ao dynamic int8 of every nn.Linear (fbgemm/x86 engine); checked: no float nn.Linear is left."""
    q = torch.ao.quantization.quantize_dynamic(copy.deepcopy(ctx.model), {torch.nn.Linear}, dtype=torch.qint8)
    kinds = {type(m).__module__ + "." + type(m).__name__ for m in q.modules()}
    left = [n for n, m in q.named_modules() if type(m) is torch.nn.Linear]
    quantised = sum(1 for m in q.modules() if type(m).__name__ == "Linear" and "quantized" in type(m).__module__)
    if left or not quantised:
        raise RuntimeError(f"quantize_dynamic left float Linear layers {left[:4]} ({kinds})")
    ctx.notes["modules"] = f"{quantised} dynamic int8 Linear ({torch.backends.quantized.engine} engine)"
    return _torch_tokens(ctx, q.forward_features)


def _onnx_file(ctx: Ctx, path: str) -> Path:
    """The library's cached export (fast_inference.artifact) of this model at the calibration frames' grid."""
    h, w = ctx.calib.shape[1:3]
    return fi.artifact(fi.PatchTokens(ctx.model, ctx.npt), ctx.fingerprint, path, h, w, ctx.work)


def _ort_tokens(ctx: Ctx, file: Path, spinning: bool = False) -> Tokens:
    sess = fi.ort_session(file, ctx.threads, spinning)

    def run(images: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(sess.run(None, {"x": ctx.preprocess(images).numpy()})[0])

    return run


def build_ort_fp32(ctx: Ctx) -> Tokens:
    return _ort_tokens(ctx, _onnx_file(ctx, "ort-fp32"))


def build_ort_fp32_spin(ctx: Ctx) -> Tokens:
    return _ort_tokens(ctx, _onnx_file(ctx, "ort-fp32"), spinning=True)


def build_ort_int8(ctx: Ctx) -> Tokens:
    return _ort_tokens(ctx, _onnx_file(ctx, "ort-int8"))


def build_ort_int8_spin(ctx: Ctx) -> Tokens:
    return _ort_tokens(ctx, _onnx_file(ctx, "ort-int8"), spinning=True)


def build_ort_int8_8bit(ctx: Ctx) -> Tokens:
    """The int8 recipe with full 8-bit weights (reduce_range off): AVX2's vpmaddubsw saturates on it."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    out = ctx.work / f"{ctx.fingerprint}-int8-8bit.onnx"
    if not out.is_file():
        quantize_dynamic(str(_onnx_file(ctx, "ort-fp32")), str(out), op_types_to_quantize=["MatMul"],
                         per_channel=True, reduce_range=False, weight_type=QuantType.QInt8,
                         extra_options={"MatMulConstBOnly": True})
    return _ort_tokens(ctx, out)


def build_ort_int8_qdq(ctx: Ctx) -> Tokens:
    """Static QDQ int8 (per-channel 7-bit weights, uint8 activations), MinMax-calibrated on real frames."""
    from onnxruntime.quantization import CalibrationDataReader, QuantFormat, QuantType, quantize_static

    class Frames(CalibrationDataReader):
        def __init__(self) -> None:
            chunks = [ctx.calib[i : i + 8] for i in range(0, len(ctx.calib), 8)]
            self.it = iter([{"x": ctx.preprocess(c).numpy()} for c in chunks])

        def get_next(self) -> dict[str, np.ndarray] | None:
            return next(self.it, None)

    out = ctx.work / f"{ctx.fingerprint}-int8-qdq.onnx"
    if not out.is_file():
        quantize_static(str(_onnx_file(ctx, "ort-fp32")), str(out), Frames(), quant_format=QuantFormat.QDQ,
                        op_types_to_quantize=["MatMul"], per_channel=True, reduce_range=True,
                        activation_type=QuantType.QUInt8, weight_type=QuantType.QInt8,
                        extra_options={"MatMulConstBOnly": True})
    return _ort_tokens(ctx, out)


def build_openvino(ctx: Ctx) -> Tokens:
    import openvino as ov

    cm = ov.Core().compile_model(str(_onnx_file(ctx, "ort-fp32")), "CPU", {
        "INFERENCE_NUM_THREADS": ctx.threads, "PERFORMANCE_HINT": "LATENCY", "INFERENCE_PRECISION_HINT": "f32"})
    req, out = cm.create_infer_request(), cm.output(0)

    def run(images: np.ndarray) -> torch.Tensor:
        return torch.from_numpy(np.array(req.infer({0: ctx.preprocess(images).numpy()})[out]))

    return run


#: name -> (builder, what it is); ``eager-fp32`` is the reference every ratio and error is against
VARIANTS: dict[str, tuple[Callable[[Ctx], Tokens], str]] = {
    "eager-fp32": (build_eager, "today's ImageEncoder: timm forward_features, fp32, inference_mode, fused SDPA"),
    "eager-bf16": (build_eager_bf16, "ImageEncoder precision='bf16': bfloat16 autocast, native only"),
    "eager-fp32-1thread": (build_eager_one_thread, "eager-fp32 on one thread (cells of 2 threads only)"),
    "eager-math-attn": (build_eager_math_attention, "timm with fused_attn=False (softmax(QK^T)V in matmuls)"),
    "mkl-packed-linear": (build_mkl_packed, "nn.Linear -> torch.ops.mkl._mkl_linear with prepacked weights"),
    "jit-freeze": (build_jit_freeze, "torch.jit.trace + freeze + optimize_for_inference"),
    "inductor": (build_inductor, "torch.compile(inductor), CPU, static shapes"),
    "inductor-freezing": (build_inductor_freezing, "torch.compile(inductor) with inductor freezing"),
    "zentorch": (build_zentorch, "torch.compile(backend='zentorch'), AMD's EPYC plugin"),
    "ao-dynamic-int8": (build_ao_dynamic, "torch.ao.quantization.quantize_dynamic of nn.Linear, qint8"),
    "ort-fp32": (build_ort_fp32, "ONNX Runtime fp32, all graph optimisations, spinning off"),
    "ort-fp32-spin": (build_ort_fp32_spin, "ONNX Runtime fp32, thread-pool spinning on (ORT's default)"),
    "ort-int8": (build_ort_int8, "ONNX Runtime dynamic int8 (fast_inference.INT8_RECIPE: per-channel 7-bit)"),
    "ort-int8-spin": (build_ort_int8_spin, "ort-int8 with thread-pool spinning on"),
    "ort-int8-8bit": (build_ort_int8_8bit, "dynamic int8 with 8-bit weights (reduce_range off)"),
    "ort-int8-qdq": (build_ort_int8_qdq, "static QDQ int8, per-channel 7-bit, calibrated on rendered frames"),
    "openvino-fp32": (build_openvino, "OpenVINO CPU plugin on the same ONNX graph, f32"),
}


# ------------------------------------------------------------------------------------------------ frames, errors
def render_frames(size: int, mesh_keep: float, tasks: tuple[str, ...] = ("drawer-open-v3", "window-close-v3",
                  "button-press-topdown-v3"), steps: int = 48) -> np.ndarray:
    """Both views of every other state of a random-action rollout per task: uint8 (N, size, size, 3)."""
    import gc

    from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
    from rewarding_dino_gym.rendering.spec import RenderSpec
    from rewarding_dino_gym.tasks.factory import make_metaworld_env

    renderer = MultiViewRenderer(RenderSpec(cameras=("gripperPOV", "corner"), width=size, height=size, fast=True,
                                            mesh_keep=mesh_keep))
    frames, rng = [], np.random.default_rng(0)
    for task in tasks:
        env = make_metaworld_env(task, seed=0)
        env.reset(seed=0)
        for i in range(steps):
            env.step(rng.uniform(-1, 1, 4).astype(np.float32))
            if i % 2:
                frames.extend(renderer.render(env))
        env.close()
        del env
        gc.collect()  # a collected env beside a live one blanks the survivor's frames (FACTS.md): one at a time
    return np.stack(frames)


def errors(out: torch.Tensor, ref: torch.Tensor) -> dict[str, float]:
    """Max |diff|, relative Frobenius error, and the smallest and mean per-token cosine similarity."""
    d = (out.double() - ref.double())
    cos = torch.nn.functional.cosine_similarity(out.double().flatten(0, 1), ref.double().flatten(0, 1), dim=-1)
    return {"max_abs": float(d.abs().max()), "rel": fi.relative_error(out, ref), "cos_min": float(cos.min()),
            "cos_mean": float(cos.mean())}


def run_all(fn: Tokens, frames: np.ndarray, batch: int) -> torch.Tensor:
    return torch.cat([fn(frames[i : i + batch]) for i in range(0, len(frames), batch)])


def stress_copy(model: torch.nn.Module) -> torch.nn.Module:
    """The same weights with every layer-scale at 1, so the blocks' (and their errors') share of the tokens is what
    a trained ViT's is, not the surrogate's 1e-5."""
    m = copy.deepcopy(model)
    with torch.no_grad():
        for blk in m.blocks:
            for name in ("gamma_1", "gamma_2"):
                if getattr(blk, name, None) is not None:
                    getattr(blk, name).fill_(1.0)
    return m


# ------------------------------------------------------------------------------------------------ timing
def cpu_busy_ticks() -> tuple[float, float]:
    """(all CPUs' busy seconds from /proc/stat, this process's CPU seconds): their difference over a loop is what
    other processes took from the cores meanwhile."""
    fields = Path("/proc/stat").read_text().split("\n")[0].split()[1:]
    busy = sum(int(v) for i, v in enumerate(fields) if i not in (3, 4)) / os.sysconf("SC_CLK_TCK")
    t = os.times()
    return busy, t.user + t.system


def round_robin(fns: dict[str, Callable[[], object]], repeats: int) -> tuple[dict[str, list[float]], float]:
    """Seconds per call of every fn, interleaved: round r calls them all, starting at the r-th (rotation), after one
    warm-up round. Also the cores' share taken by other processes meanwhile (0..ncpu)."""
    names = list(fns)
    for n in names:
        fns[n]()
    times: dict[str, list[float]] = {n: [] for n in names}
    busy0, own0, t0 = *cpu_busy_ticks(), time.perf_counter()
    for r in range(repeats):
        for n in names[r % len(names):] + names[: r % len(names)]:
            t = time.perf_counter()
            fns[n]()
            times[n].append(time.perf_counter() - t)
    busy1, own1 = cpu_busy_ticks()
    return times, ((busy1 - busy0) - (own1 - own0)) / (time.perf_counter() - t0)


def build_variants(ctx: Ctx, names: list[str]) -> tuple[dict[str, Tokens], dict[str, dict[str, Any]]]:
    """Every named variant that builds here (a missing optional package or a failing path is recorded, not
    fatal), with its build seconds and notes."""
    built, info = {}, {}
    for name in names:
        ctx.notes = {}
        t = time.perf_counter()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                built[name] = VARIANTS[name][0](ctx)
            info[name] = {"build_s": round(time.perf_counter() - t, 2), **ctx.notes}
        except Exception as e:  # an optional backend missing or broken here: say why and go on
            info[name] = {"skipped": f"{type(e).__name__}: {str(e).splitlines()[0][:200]}"}
    return built, info


# ------------------------------------------------------------------------------------------------ per-op profiles
OP_CLASSES = ("linear", "attention", "patch_embed", "layer_norm", "gelu", "other")


def _torch_class(name: str) -> str:
    if name in ("aten::addmm", "aten::mm", "aten::linear", "quantized::linear_dynamic", "mkl::_mkl_linear"):
        return "linear"
    if "scaled_dot_product" in name or name in ("aten::bmm", "aten::_softmax", "aten::baddbmm"):
        return "attention"
    if "convolution" in name:
        return "patch_embed"
    return {"aten::native_layer_norm": "layer_norm", "aten::gelu": "gelu"}.get(name, "other")


def torch_op_profile(fn: Callable[[], object], runs: int = 10) -> dict[str, float]:
    """Self CPU seconds per call by op class (torch profiler)."""
    from torch.profiler import ProfilerActivity, profile

    fn()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(runs):
            fn()
    out = dict.fromkeys(OP_CLASSES, 0.0)
    for ev in prof.key_averages():
        if ev.key.startswith(("aten::", "quantized::", "mkl::", "mkldnn::")) or "::" in ev.key:
            out[_torch_class(ev.key)] += ev.self_cpu_time_total / 1e6 / runs
    return out


def _ort_class(op: str, shapes: list[dict[str, list[int]]]) -> str:
    first = next(iter(shapes[0].values())) if shapes else []
    if op in ("MatMul", "FusedMatMul", "DynamicQuantizeMatMul", "MatMulInteger", "QLinearMatMul", "Gemm",
              "MatMulIntegerToFloat"):
        return "attention" if len(first) == 4 else "linear"
    if op in ("Conv", "NchwcConv", "ReorderInput", "ReorderOutput"):
        return "patch_embed"
    if op in ("DynamicQuantizeLinear", "QuantizeLinear", "DequantizeLinear"):
        return "linear"
    if op == "Softmax":
        return "attention"
    return {"LayerNormalization": "layer_norm", "SkipLayerNormalization": "layer_norm", "Gelu": "gelu",
            "BiasGelu": "gelu", "Erf": "gelu"}.get(op, "other")


def ort_op_profile(file: Path, threads: int, x: np.ndarray, runs: int = 10) -> dict[str, float]:
    """Kernel seconds per call by op class (ONNX Runtime's profiler)."""
    import onnxruntime as ort

    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.intra_op_num_threads, so.inter_op_num_threads = threads, 1
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    so.enable_profiling = True
    so.profile_file_prefix = str(Path(tempfile.gettempdir()) / f"ort_profile_{os.getpid()}")
    sess = ort.InferenceSession(str(file), so, providers=["CPUExecutionProvider"])
    for _ in range(runs + 1):
        sess.run(None, {"x": x})
    prof = Path(sess.end_profiling())
    events = json.loads(prof.read_text())
    prof.unlink()
    out = dict.fromkeys(OP_CLASSES, 0.0)
    for ev in events:
        if ev.get("cat") == "Node" and ev["name"].endswith("_kernel_time"):
            out[_ort_class(ev["args"]["op_name"], ev["args"].get("input_type_shape", []))] += ev["dur"] / 1e6
    return {k: v / (runs + 1) for k, v in out.items()}


def op_rows(name: str, per_call: dict[str, float], flops: dict[str, float], batch: int,
            peak: float) -> list[dict[str, Any]]:
    """Per op class: ms per frame, share, GFLOP/s (flop classes only) and its share of the measured GEMM peak."""
    total = sum(per_call.values())
    rows = []
    for cls, s in per_call.items():
        f = flops.get(cls, 0.0) * batch
        g = f / s / 1e9 if f and s else None
        rows.append({"variant": name, "op": cls, "ms_frame": 1e3 * s / batch, "share": s / total if total else 0.0,
                     "gflops": g, "of_peak": g / peak if g else None})
    return rows


# ------------------------------------------------------------------------------------------------ one configuration
def stress_errors(enc: ImageEncoder, names: list[str], calib: np.ndarray, test: np.ndarray, batch: int,
                  threads: int, work: Path) -> dict[str, dict[str, float]]:
    """Every (not compiled) variant's error against eager on the stress copy (layer-scales 1)."""
    m = stress_copy(enc.model)
    fp = weights_fingerprint(m, hashlib.sha256(b"stress"))
    ctx = Ctx(m, enc.num_prefix_tokens, fp, enc.preprocess, threads, batch, work, calib)
    fns, _ = build_variants(ctx, [n for n in names if n not in (*COMPILED, "eager-fp32-1thread")])
    ref = run_all(fns["eager-fp32"], test, batch)
    return {n: errors(run_all(f, test, batch), ref) for n, f in fns.items()}


def paired_ratio(times: list[float], ref: list[float]) -> float:
    """Median over rounds of (this variant's time / eager's time in the same round): adjacent calls see the same
    background load, so the ratio is steadier than the ratio of the medians when the load comes and goes."""
    return float(np.median(np.asarray(times) / np.asarray(ref)))


def measure_loop(enc: ImageEncoder, names: list[str], calib: np.ndarray, test: np.ndarray, batch: int,
                 threads: int, repeats: int, work: Path) -> dict[str, Any]:
    """One (batch, threads) cell: build, check errors, time round-robin with the two GEMM peak probes."""
    ctx = Ctx(enc.model, enc.num_prefix_tokens, enc.fingerprint, enc.preprocess, threads, batch, work, calib)
    fns, info = build_variants(ctx, names)
    ref = run_all(fns["eager-fp32"], test, batch)
    errs = {n: errors(run_all(f, test, batch), ref) for n, f in fns.items()}
    imgs = test[:batch]
    calls: dict[str, Callable[[], object]] = {n: (lambda f=f: f(imgs)) for n, f in fns.items()}
    probes = {"peak:sgemm-1024": sgemm_probe(), "peak:ort-int8-gemm-1024": int8_gemm_probe(work, threads)}
    calls.update({k: v[0] for k, v in probes.items()})
    load0 = os.getloadavg()[0]
    times, other = round_robin(calls, repeats)
    med = {n: float(np.median(v)) for n, v in times.items()}
    return {"batch": batch, "threads": threads, "other_processes_cores": round(other, 2),
            "loadavg_1min": [round(load0, 2), round(os.getloadavg()[0], 2)],
            "peaks_gflops": {k: probes[k][1] / med[k] / 1e9 for k in probes},
            "variants": {n: {"ms_frame": 1e3 * med[n] / batch, "ratio": paired_ratio(times[n], times["eager-fp32"]),
                             "ratio_of_medians": med[n] / med["eager-fp32"],
                             "spread_ms_frame": [1e3 * float(np.percentile(times[n], q)) / batch for q in (25, 75)],
                             "times_s": [round(t, 6) for t in times[n]], "errors": errs[n], **info[n]} for n in fns},
            "skipped": {n: i["skipped"] for n, i in info.items() if "skipped" in i}}


def measure_config(spec: dict[str, Any], names: list[str], threads_list: list[int], batches: tuple[int, ...],
                   repeats: int, work: Path, profile: bool) -> dict[str, Any]:
    size, depth = spec["size"], spec["depth"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        enc = ImageEncoder(weights="random", image_size=size, model_kwargs={"depth": depth} if depth != 12 else {})
    frames = render_frames(size, spec["mesh_keep"])
    calib, test = frames[0::2], frames[1::2][: 32 if size <= 64 else 16]  # calibration and error frames apart
    flops = encoder_flops(enc.model, size)
    out: dict[str, Any] = {"size": size, "depth": depth, "fingerprint": enc.fingerprint, "flops_frame": flops,
                           "frames": {"calibration": len(calib), "error": len(test)}, "cells": []}
    out["stress_errors"] = stress_errors(enc, names, calib, test, batches[0], threads_list[0], work)
    before = torch.get_num_threads()
    try:
        for threads in threads_list:
            torch.set_num_threads(threads)
            for batch in batches:
                use = [n for n in names if (n not in COMPILED or threads in spec["compile_threads"])
                       and (n != "eager-fp32-1thread" or threads > 1)]
                print(f"  {size} px / {depth} blocks, batch {batch}, {threads} thread(s): {len(use)} variants",
                      flush=True)
                out["cells"].append(measure_loop(enc, use, calib, test, batch, threads, repeats, work))
        if profile:
            torch.set_num_threads(1)
            out["ops"] = profile_ops(enc, names, calib, test[: batches[-1]], work, flops)
    finally:
        torch.set_num_threads(before)
    return out


def probe_peaks(work: Path, runs: int = 5) -> dict[str, float]:
    """Both GEMM peaks (one thread) now: the load changes by the minute, so each profile gets its own."""
    probes = {"sgemm": sgemm_probe(), "int8": int8_gemm_probe(work, 1)}
    times, _ = round_robin({k: v[0] for k, v in probes.items()}, runs)
    return {k: probes[k][1] / float(np.median(times[k])) / 1e9 for k in probes}


def profile_ops(enc: ImageEncoder, names: list[str], calib: np.ndarray, imgs: np.ndarray, work: Path,
                flops: dict[str, float]) -> list[dict[str, Any]]:
    """Where the time goes (one thread, the largest batch): eager and torch.ao int8 (torch profiler), ORT fp32 and
    int8 (ORT profiler); each op class's GFLOP/s against GEMM peaks measured just before that profile (the int8
    GEMM peak for the int8 variants' Linear layers, the sgemm peak otherwise)."""
    batch = len(imgs)
    ctx = Ctx(enc.model, enc.num_prefix_tokens, enc.fingerprint, enc.preprocess, 1, batch, work, calib)
    rows: list[dict[str, Any]] = []
    x = enc.preprocess(imgs)
    for name in ("eager-fp32", "ao-dynamic-int8", "ort-fp32", "ort-int8"):
        if name not in names:
            continue
        peaks = probe_peaks(work)
        if name.startswith("ort"):
            per_call = ort_op_profile(_onnx_file(ctx, name), 1, x.numpy())
        else:
            fn = VARIANTS[name][0](ctx)
            per_call = torch_op_profile(lambda fn=fn: fn(imgs))
        got = op_rows(name, per_call, flops, batch, peaks["sgemm"])
        for r in got:
            r["peaks_gflops"] = peaks
            if "int8" in name and r["op"] == "linear" and r["gflops"]:
                r["of_peak"] = r["gflops"] / peaks["int8"]
        rows += got
    return rows


# ------------------------------------------------------------------------------------------------ report
def _f(v: float | None, fmt: str = ".2f") -> str:
    return "-" if v is None else format(v, fmt)


def speed_tables(res: dict[str, Any]) -> str:
    """Markdown: per configuration and cell, every variant's ms/frame, ratio, errors and GFLOP/s."""
    peak_nominal = res["peak"]["fp32_fma_per_core"]
    parts = []
    for cfg in res["configs"]:
        total = cfg["flops_frame"]["total"]
        stress = cfg["stress_errors"]
        parts.append(f"\n## {cfg['size']} px, {cfg['depth']} blocks ({total / 1e6:.0f} MFLOP per frame; "
                     f"errors on {cfg['frames']['error']} rendered frames)\n")
        for cell in cfg["cells"]:
            p = cell["peaks_gflops"]
            floor = floors(cfg["flops_frame"], p, cell["variants"]["eager-fp32"]["ms_frame"])
            parts.append(f"\n### batch {cell['batch']}, {cell['threads']} thread(s) — other processes used "
                         f"{cell['other_processes_cores']:.2f} of {os.cpu_count()} cores; measured peaks: sgemm "
                         f"{p['peak:sgemm-1024']:.0f} GFLOP/s, ORT int8 GEMM {p['peak:ort-int8-gemm-1024']:.0f} "
                         f"GOP/s; nominal FMA peak {peak_nominal * cell['threads']:.0f}. Floors (every FLOP at the "
                         f"measured peak): fp32 {floor['fp32']:.2f}x eager, int8 Linear layers + fp32 rest "
                         f"{floor['int8']:.2f}x eager\n")
            rows = []
            for name, v in sorted(cell["variants"].items(), key=lambda kv: kv[1]["ratio"]):
                g = total / (v["ms_frame"] / 1e3) / 1e9
                s = stress.get(name, {})
                rows.append([name, f"{v['ms_frame']:.2f}", f"{v['ratio']:.2f}",
                             _f(v.get("ratio_of_medians")), f"{v['errors']['rel']:.1e}",
                             _f(s.get("rel"), ".1e"), _f(s.get("cos_min"), ".5f"), f"{g:.0f}",
                             f"{g / p['peak:sgemm-1024']:.0%}", v.get("compile_s", v.get("build_s", "-"))])
            parts.append(table(["variant", "ms/frame", "x eager (paired)", "x eager (medians)", "rel err",
                                "rel err (stress)", "min cos (stress)", "GFLOP/s", "of fp32 sgemm peak",
                                "build/compile s"], rows))
            if cell["skipped"]:
                parts.append("\nskipped: " + "; ".join(f"{k} ({v})" for k, v in cell["skipped"].items()))
        if cfg.get("ops"):
            parts.append("\n\nper op class (1 thread, profiler time; GFLOP/s of the classes with FLOPs, against GEMM "
                         "peaks measured just before each profile: int8 GEMM for int8 Linear layers, sgemm else)\n")
            parts.append(table(["variant", "op", "ms/frame", "share", "GFLOP/s", "of peak", "peaks sgemm / int8"],
                               [[r["variant"], r["op"], f"{r['ms_frame']:.3f}", f"{r['share']:.0%}",
                                 _f(r["gflops"], ".0f"), _f(r["of_peak"], ".0%"),
                                 "{sgemm:.0f} / {int8:.0f}".format(**r["peaks_gflops"]) if "peaks_gflops" in r else "-"]
                                for r in cfg["ops"]]))
    return "\n".join(parts)


def floors(flops: dict[str, float], peaks: dict[str, float], eager_ms: float) -> dict[str, float]:
    """The shortest time per frame each arithmetic allows, as a fraction of eager's: every FLOP at the measured
    sgemm peak (fp32), or the Linear GEMMs at the measured int8 GEMM peak and the rest at the sgemm peak (int8)."""
    fp32, int8 = peaks["peak:sgemm-1024"] * 1e9, peaks["peak:ort-int8-gemm-1024"] * 1e9
    t_fp32 = flops["total"] / fp32
    t_int8 = flops["linear"] / int8 + (flops["total"] - flops["linear"]) / fp32
    return {"fp32": 1e3 * t_fp32 / eager_ms, "int8": 1e3 * t_int8 / eager_ms}


def speed_main(args: argparse.Namespace) -> None:
    names = args.variants or list(VARIANTS)
    specs = [{"rl": RL_SPEC, "full": FULL_SPEC}[c] for c in (["rl"] if args.quick else args.configs)]
    work = Path(args.work or tempfile.mkdtemp(prefix="encoder_floor_"))
    res: dict[str, Any] = {"machine": machine(), "cpu_kind": cpu_kind_line(), "caps": {k: os.environ.get(k)
                           for k in ISA_CAPS}, "peak": nominal_peak_gflops(), "repeats": args.repeats,
                           "versions": _versions(), "variants": {k: v[1] for k, v in VARIANTS.items()}, "configs": []}
    print(res["cpu_kind"], flush=True)
    t0 = time.perf_counter()
    for spec in specs:
        batches = spec["batches"][:1] if args.quick else spec["batches"]
        threads = args.threads[:1] if args.quick else args.threads
        res["configs"].append(measure_config(spec, names, threads, batches, args.repeats, work, not args.quick))
    res["seconds"] = time.perf_counter() - t0
    text = (f"# Encoder inference paths — {res['machine']}\n\n{res['cpu_kind']}\n\nversions: {res['versions']}; "
            f"median of {args.repeats} interleaved rounds\n" + speed_tables(res))
    print(text)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"{args.tag}.json").write_text(json.dumps(res, indent=1) + "\n")
        cmd = " ".join(["python benchmarks/bench_encoder_floor.py", *sys.argv[1:]])
        (args.out / f"{args.tag}.md").write_text(f"<!-- {cmd} -->\n{text}\n")
    print(f"\n(total {res['seconds']:.0f} s)")


def _versions() -> dict[str, str]:
    out = {"torch": torch.__version__}
    for mod in ("timm", "onnxruntime", "onnx", "onnxscript", "openvino", "zentorch"):
        with contextlib.suppress(Exception):
            out[mod] = __import__(mod).__version__
    return out


# ------------------------------------------------------------------------------------------------ quality
def quality_backends(enc: ImageEncoder, names: list[str], calib: np.ndarray, threads: int, work: Path,
                     stress: bool = False) -> dict[str, Tokens]:
    model = stress_copy(enc.model) if stress else enc.model
    fp = weights_fingerprint(model, hashlib.sha256(b"stress")) if stress else enc.fingerprint
    ctx = Ctx(model, enc.num_prefix_tokens, fp, enc.preprocess, threads, 16, work, calib)
    fns, info = build_variants(ctx, [n for n in names if n != "fp16-rounded"])
    for n, i in info.items():
        if "skipped" in i:
            print(f"  {n} skipped: {i['skipped']}")
    if "fp16-rounded" in names:  # what a feature cache stores: the rounding every cached evaluation already has
        fns["fp16-rounded"] = lambda images: fns["eager-fp32"](images).half().float()
    return fns


def task_scores(model: Any, ds: Any, task: str, rows: np.ndarray, fns: dict[str, Tokens]) -> dict[str, np.ndarray]:
    """The head's scores of ``rows`` (first training prompt, the head's own views) from each backend's tokens."""
    views = [ds.frame_images(rows, cam) for cam in model.config.render.cameras]
    goal = model.goal_embedding(ds.task_spec(task).prompts[0])
    out = {}
    model.head.eval()
    for name, fn in fns.items():
        tok = run_all(fn, np.concatenate(views), 16)
        tok = tok.view(len(views), len(rows), *tok.shape[1:]).transpose(0, 1)
        with torch.inference_mode():
            out[name] = np.concatenate([model.head(tok[i : i + 256], goal).float().numpy()
                                        for i in range(0, len(rows), 256)])
    return out


def probe_scores(ds: Any, rows: np.ndarray, cams: tuple[str, ...], fns: dict[str, Tokens]
                 ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """A ridge probe standing in for a head: fitted on the fp32 eager tokens (both views, flattened) of the even
    trajectories, it scores the odd ones from each backend's tokens, as a head trained on fp32 features would be
    deployed on a fast path's."""
    from sklearn.linear_model import RidgeCV

    views = [ds.frame_images(rows, cam) for cam in cams]
    feats = {}
    for name, fn in fns.items():
        tok = run_all(fn, np.concatenate(views), 16)
        feats[name] = tok.view(len(views), len(rows), -1).transpose(0, 1).reshape(len(rows), -1).double().numpy()
    train = ds.index["traj"][rows] % 2 == 0
    mu, sd = feats["eager-fp32"][train].mean(0), feats["eager-fp32"][train].std(0) + 1e-6
    probe = RidgeCV(alphas=np.logspace(0, 5, 6)).fit((feats["eager-fp32"][train] - mu) / sd,
                                                     ds.index["reward_norm"][rows][train])
    return rows[~train], {n: probe.predict((f[~train] - mu) / sd).astype(np.float32) for n, f in feats.items()}


def quality_metrics(ix: dict[str, np.ndarray], rows: np.ndarray, scores: dict[str, np.ndarray], pairs: int,
                    rng: np.random.Generator) -> dict[str, dict[str, Any]]:
    from rewarding_dino_gym.evaluation.evaluate import trajectory_taus
    from rewarding_dino_gym.evaluation.metrics import pairwise_accuracy, sample_pairs

    r = ix["reward_norm"][rows]
    a, b = sample_pairs(np.zeros(len(rows)), r, pairs, rng, oriented=True)
    ref = scores["eager-fp32"]
    out = {}
    for name, s in scores.items():
        taus = trajectory_taus(ix, rows, s)
        out[name] = {"accuracy": pairwise_accuracy(s[a], s[b], r[a], r[b]),
                     "tau_random": float(np.mean(taus["random"])) if taus["random"] else None,
                     "tau_expert": float(np.mean(taus["expert"])) if taus["expert"] else None,
                     "max_score_diff_of_spread": float(np.abs(s - ref).max() / np.ptp(ref)),
                     "pair_flips": float(np.mean(np.sign(s[a] - s[b]) != np.sign(ref[a] - ref[b])))}
    return out


def quality_main(args: argparse.Namespace) -> None:
    from rewarding_dino_gym.collect.dataset import Dataset
    from rewarding_dino_gym.model.reward_model import RewardModel

    before = torch.get_num_threads()
    torch.set_num_threads(args.threads[0])
    ds = Dataset(args.dataset)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if args.stress_probe:  # no head: a ridge probe on the stress copy of a surrogate of this depth
            enc = ImageEncoder(weights="random", image_size=ds.render.width, model_kwargs=(
                {"depth": args.stress_probe} if args.stress_probe != 12 else {}))
            label, cams = f"ridge probe on the stress surrogate ({args.stress_probe} blocks, layer-scale 1)", (
                ds.render.cameras[:2])
        else:
            model = RewardModel.from_pretrained(args.head)
            differ = model.config.render.pixels_match(ds.render)
            if differ:
                raise SystemExit(f"{args.dataset} was rendered unlike {args.head}'s training data ({differ})")
            enc, label, cams = model.image_encoder, args.head, model.config.render.cameras
    work = Path(args.work or tempfile.mkdtemp(prefix="encoder_floor_"))
    spaced = np.arange(0, ds.num_frames, max(1, ds.num_frames // 64))[:64]  # static int8's calibration frames
    calib = ds.frame_images(spaced, cams[1])
    fns = quality_backends(enc, ["eager-fp32", *args.paths], calib, args.threads[0], work, bool(args.stress_probe))
    where = f"{args.dataset.name} (collected as README.md, Reward quality, says)"  # no machine's path
    rng, res = np.random.default_rng(0), {"head": label, "dataset": where, "tasks": {}}
    t0 = time.perf_counter()
    try:
        for task in ds.tasks:
            rows = ds.task_rows(task)[:: args.stride]
            if args.stress_probe:
                rows, scores = probe_scores(ds, rows, cams, fns)
            else:
                scores = task_scores(model, ds, task, rows, fns)
            res["tasks"][task] = quality_metrics(ds.index, rows, scores, args.pairs, rng)
            print(f"  {task}: {len(rows)} states, {time.perf_counter() - t0:.0f} s", flush=True)
    finally:
        torch.set_num_threads(before)
    res["summary"] = quality_summary(res["tasks"])
    print(quality_table(res))
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / f"quality_{args.tag}.json").write_text(json.dumps(res, indent=1) + "\n")
        (args.out / f"quality_{args.tag}.md").write_text(quality_table(res) + "\n")


def quality_summary(tasks: dict[str, dict[str, dict[str, Any]]]) -> dict[str, dict[str, float]]:
    """Per backend, the mean over tasks and the largest per-task |delta| against fp32 eager."""
    names = next(iter(tasks.values())).keys()
    out = {}
    for n in names:
        d: dict[str, float] = {}
        for k in ("accuracy", "tau_random", "tau_expert"):
            vals = [(t[n][k], t["eager-fp32"][k]) for t in tasks.values() if t[n][k] is not None]
            d[k] = float(np.mean([v for v, _ in vals]))
            d[f"max_abs_delta_{k}"] = float(max(abs(v - e) for v, e in vals))
        d["pair_flips"] = float(np.mean([t[n]["pair_flips"] for t in tasks.values()]))
        d["max_score_diff_of_spread"] = float(max(t[n]["max_score_diff_of_spread"] for t in tasks.values()))
        out[n] = d
    return out


def quality_table(res: dict[str, Any]) -> str:
    rows = [[n, f"{s['accuracy']:.4f}", f"{s['max_abs_delta_accuracy']:.4f}", f"{s['tau_random']:.4f}",
             f"{s['max_abs_delta_tau_random']:.4f}", f"{s['tau_expert']:.4f}", f"{s['max_abs_delta_tau_expert']:.4f}",
             f"{s['pair_flips']:.4f}", f"{s['max_score_diff_of_spread']:.2e}"] for n, s in res["summary"].items()]
    return (f"# Head quality per token path: {res['head']} on {res['dataset']} ({len(res['tasks'])} tasks)\n\n"
            + table(["tokens from", "accuracy", "max |d acc| (task)", "tau random", "max |d|", "tau expert",
                     "max |d|", "pair flips", "max |d score| / spread"], rows))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("mode", nargs="?", choices=("speed", "quality"), default="speed")
    ap.add_argument("--quick", action="store_true", help="RL configuration only: batch 8, 1 thread, no profile")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/results/encoder_floor"))
    ap.add_argument("--tag", default="native", help="names the output files (native, avx2_caps, ...)")
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeats", type=int, default=11, help="interleaved rounds (the median is reported)")
    ap.add_argument("--variants", nargs="+", choices=list(VARIANTS), help="default: all")
    ap.add_argument("--configs", nargs="+", choices=("rl", "full"), default=["rl", "full"],
                    help="rl: 64 px / 4 blocks, batches 8 and 16; full: 224 px / 12 blocks, batches 1 and 8")
    ap.add_argument("--work", help="where ONNX files go (default: a fresh temporary directory)")
    ap.add_argument("--dataset", type=Path, help="quality: an evaluation dataset (rdino collect)")
    ap.add_argument("--head", default="rdino-surrogate-v2-s16d4-64m02-24task", help="quality: a head")
    ap.add_argument("--paths", nargs="+", default=["ort-int8", "ort-fp32", "ao-dynamic-int8", "fp16-rounded"],
                    help="quality: the token paths scored beside eager-fp32")
    ap.add_argument("--pairs", type=int, default=20_000, help="quality: sampled pairs per task")
    ap.add_argument("--stride", type=int, default=1, help="quality: every stride-th state of each task")
    ap.add_argument("--stress-probe", type=int, metavar="DEPTH", help="quality: instead of a head, a ridge probe "
                    "on the stress copy (layer-scale 1) of a DEPTH-block surrogate, where int8 errors are visible")
    args = ap.parse_args()
    if args.quick:
        args.repeats = min(args.repeats, 5)
    warnings.simplefilter("ignore")
    if args.mode == "quality":
        if args.dataset is None:
            ap.error("quality needs --dataset")
        quality_main(args)
    else:
        speed_main(args)


if __name__ == "__main__":
    main()
