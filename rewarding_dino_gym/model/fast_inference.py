"""Faster CPU inference of the frozen image encoder's patch tokens: the backend of
:class:`~rewarding_dino_gym.model.encoders.ImageEncoder` when its ``precision`` is ``int8`` (``precision="auto"``
picks it for the surrogate encoder on a CPU without AMX: :func:`~.precision.resolve_encoder_numerics`).

Why: at the RL configuration (64 px, 4 blocks, batches of 8-16 frames) the float32 eager encoder spends ~80% of its
time in Linear GEMMs that already run at ~75-90% of a measured large-SGEMM peak (``benchmarks/results/
encoder_floor/``), so no float32 path can go much below ~0.7x of it: the lever left on an AVX2 CPU is int8 GEMMs,
whose ``vpmaddubsw`` kernels do up to ~2x the multiply-adds per cycle of float32 FMA (AVX512-VNNI's ``vpdpbusd``:
6-7x measured, which makes int8 faster than bf16 autocast on CPUs with AVX512-BF16 but no AMX). The paths
(:data:`FAST_PATHS`):

* ``"eager-fp32"``: the timm module itself (the reference; what ``ImageEncoder.encode`` runs today);
* ``"ort-fp32"``: the same float32 graph through ONNX Runtime (same sums in another order: float32 rounding);
* ``"ort-int8"``: ONNX Runtime with the Linear layers' MatMuls dynamically quantised (:data:`INT8_RECIPE`): weights
  int8 per output channel, activations uint8 per tensor and batch, int32 accumulation. The patch embedding,
  attention (QK^T, softmax, AV), LayerNorms, GELU, RoPE and the residual stream stay float32.

The ONNX files are exported once per (encoder fingerprint, image grid, path, recipe) into a cache directory
(:func:`cache_dir`), written atomically with a JSON sidecar holding their sha256, and loaded as ONNX protobuf
(never pickled). A file whose sha256 does not match its sidecar is exported again. Each backend checks its tokens
against the eager model's on a probe batch when built (``verify=True``), so an exporter regression fails loudly.

The ``ort-*`` paths need the ``fast`` extra (``pip install 'rewarding_dino_gym[fast]'``: onnxruntime, and onnx +
onnxscript for the export; a cached file runs with onnxruntime alone).

Example:
    >>> import tempfile, warnings
    >>> from rewarding_dino_gym.model.encoders import ImageEncoder
    >>> from rewarding_dino_gym.model.precision import int8_available
    >>> with warnings.catch_warnings():
    ...     warnings.simplefilter("ignore")  # the random-init surrogate warns
    ...     enc = ImageEncoder(weights="random", image_size=32, model_kwargs={"depth": 1})
    >>> images = np.zeros((2, 32, 32, 3), np.uint8)
    >>> path = "ort-int8" if int8_available() else "eager-fp32"  # without the fast extra: the eager reference
    >>> fast = FastPatchTokens.from_encoder(enc, path, root=tempfile.mkdtemp())  # exports once (seconds)
    >>> tokens, grid = fast.encode(images)  # the (N, h*w, D) float32 tokens of enc.encode(images)
    >>> tokens.shape, grid, relative_error(tokens, enc.encode(images)[0]) < int8_relative_error_bound(1)
    (torch.Size([2, 4, 384]), (2, 2), True)
"""

from __future__ import annotations

import contextlib
import hashlib
import io
import json
import logging
import os
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from rewarding_dino_gym.model.precision import FAST_EXTRA

FAST_PATHS: tuple[str, ...] = ("eager-fp32", "ort-fp32", "ort-int8")
#: what an ONNX path's file is made with; bump when the export or the quantisation changes (it keys the cache)
FAST_RECIPE = 1
#: ONNX opset of the export: 20 has a ``Gelu`` op (ORT runs it fused; opset 17-19 spell it Div/Erf/Add/Mul/Mul)
OPSET = 20
#: the int8 recipe (onnxruntime.quantization.quantize_dynamic arguments). ``reduce_range``: 7-bit weights, because
#: AVX2 CPUs without VNNI multiply uint8 x int8 pairs with ``vpmaddubsw``, which saturates its int16 pair sums
#: (255 * 127 * 2 > 32767): with 8-bit weights the tokens' error is ~10x larger there (measured 12% vs 1.1%
#: relative on a stress model), and with 7-bit weights (255 * 64 * 2 < 32767) the integer GEMMs are exact on every
#: ISA (AVX2, AVX512-VNNI, AMX): no machine saturates where another does not.
INT8_RECIPE: dict[str, Any] = {"op_types_to_quantize": ["MatMul"], "per_channel": True, "reduce_range": True,
                               "weight_type": "QInt8", "extra_options": {"MatMulConstBOnly": True}}
CACHE_ENV_VAR = "RDINO_ONNX_CACHE"
#: a built backend's tokens must match the eager model's within this relative (Frobenius) error on the probe batch:
#: float32 reordering is ~1e-6; int8 (:func:`int8_relative_error_bound`) is checked against its own bound
FP32_VERIFY_REL = 1e-4


class FastPathError(ValueError):
    """An unknown fast path, a missing optional dependency, or a backend whose tokens fail its check."""


def check_fast_path(path: str) -> str:
    if path not in FAST_PATHS:
        raise FastPathError(f"unknown fast inference path {path!r}; use one of {FAST_PATHS} "
                            f"(eager-fp32: today's timm forward; ort-*: ONNX Runtime, {FAST_EXTRA})")
    return path


def int8_relative_error_bound(depth: int) -> float:
    """A generous bound on the tokens' relative error from :data:`INT8_RECIPE` for a ``depth``-block ViT.

    Per Linear: 7-bit per-channel weights round with a step of max|w|/63, i.e. a relative RMS error of
    ~1/(63 sqrt(12)) * max|w|/rms(w) <= ~0.008 for uniform-like rows; 8-bit activations over a per-batch range of
    ~8 sigma, ~8/(255 sqrt(12)) ~ 0.009. Together ~0.012 per Linear output. A block's branch adds that error to a
    residual stream it does not dominate, and the errors of the blocks add like independent noise, so tokens move
    by ~0.012 * sqrt(depth) at most; twice that is the bound (measured with layer-scales 1 on rendered Meta-World
    frames: 0.011 at 4 blocks, 0.014 at 12; bound 0.048 and 0.083).
    """
    return 2 * 0.012 * max(1, depth) ** 0.5


def cache_dir() -> Path:
    """``$RDINO_ONNX_CACHE``, else ``$XDG_CACHE_HOME/rewarding_dino_gym/onnx`` (``~/.cache/...``)."""
    if os.environ.get(CACHE_ENV_VAR):
        return Path(os.environ[CACHE_ENV_VAR])
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    return base / "rewarding_dino_gym" / "onnx"


class PatchTokens(torch.nn.Module):
    """The exported forward: ``forward_features`` without the prefix (CLS + register) tokens, as ImageEncoder."""

    def __init__(self, model: torch.nn.Module, num_prefix_tokens: int) -> None:
        super().__init__()
        self.model = model
        self.num_prefix_tokens = int(num_prefix_tokens)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.model.forward_features(x)[:, self.num_prefix_tokens :]


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _atomic_target(final: Path) -> Path:
    """A temporary name beside ``final`` (same file system, so the rename is atomic)."""
    final.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=final.stem + ".", suffix=".tmp.onnx", dir=final.parent)
    os.close(fd)
    return Path(tmp)


@contextlib.contextmanager
def _quiet_logs() -> Any:
    """Warnings off while exporting and quantising: onnxscript's constant-folding notes and onnxruntime's advice to
    pre-process, which it logs through ``logging.warning`` (that would also configure a handler-less root logger:
    not this library's to configure). Errors still raise."""
    root, null = logging.getLogger(), logging.NullHandler()
    root.addHandler(null)
    was = logging.root.manager.disable
    logging.disable(logging.WARNING)
    try:
        yield
    finally:
        logging.disable(was)
        root.removeHandler(null)


def export_onnx(module: PatchTokens, height: int, width: int, out: Path) -> Path:
    """Export ``module`` for float32 ``(N, 3, height, width)`` inputs (N dynamic) to ``out``, atomically."""
    try:
        import onnxscript  # noqa: F401  (torch.onnx's dynamo exporter needs it; say so before torch does)
    except ImportError as e:
        raise FastPathError(f"exporting the encoder to ONNX needs onnx and onnxscript: {FAST_EXTRA}") from e
    x = torch.zeros(2, 3, height, width)
    tmp = _atomic_target(out)
    try:
        # the exporter prints its progress to stdout; keep it for the error message only
        log = io.StringIO()
        # torch.export traces with autograd's dispatch keys: leave a caller's inference_mode for the export
        with contextlib.redirect_stdout(log), _quiet_logs(), torch.inference_mode(False), torch.no_grad():
            torch.onnx.export(module.eval(), (x,), str(tmp), input_names=["x"], output_names=["tokens"],
                              opset_version=OPSET, dynamo=True, external_data=False,
                              dynamic_shapes={"x": {0: torch.export.Dim("batch", min=1)}})
        tmp.replace(out)
    except Exception as e:
        tmp.unlink(missing_ok=True)
        raise FastPathError(f"ONNX export of the encoder failed: {e}\n{log.getvalue()[-2000:]}") from e
    return out


def quantize_int8(src: Path, out: Path) -> Path:
    """:data:`INT8_RECIPE` applied to the float32 graph ``src``, written atomically to ``out``."""
    from onnxruntime.quantization import QuantType, quantize_dynamic

    kwargs = {**INT8_RECIPE, "weight_type": getattr(QuantType, INT8_RECIPE["weight_type"])}
    tmp = _atomic_target(out)
    try:
        with _quiet_logs():
            quantize_dynamic(str(src), str(tmp), **kwargs)
        tmp.replace(out)
    finally:
        tmp.unlink(missing_ok=True)
    return out


def _versions() -> dict[str, str]:
    import onnxruntime

    out = {"torch": torch.__version__, "onnxruntime": onnxruntime.__version__}
    with contextlib.suppress(ImportError):
        import onnx

        out["onnx"] = onnx.__version__
    return out


def artifact(module: PatchTokens, fingerprint: str, path: str, height: int, width: int,
             root: Path | None = None) -> Path:
    """The cached ONNX file of ``path`` for this encoder and grid: made when missing or when its sha256 does not
    match its sidecar (a torn or edited file)."""
    root = Path(root) if root is not None else cache_dir()
    name = f"{fingerprint}-{height}x{width}-{path}-r{FAST_RECIPE}"
    final, sidecar = root / f"{name}.onnx", root / f"{name}.json"
    if final.is_file() and sidecar.is_file():
        with contextlib.suppress(ValueError, KeyError):
            if json.loads(sidecar.read_text())["sha256"] == _sha256(final):
                return final
    if path == "ort-int8":  # quantised from the float32 file, itself cached
        quantize_int8(artifact(module, fingerprint, "ort-fp32", height, width, root), final)
    else:
        export_onnx(module, height, width, final)
    meta = {"fingerprint": fingerprint, "path": path, "grid": [height, width], "recipe": FAST_RECIPE,
            "opset": OPSET, "int8": INT8_RECIPE if path == "ort-int8" else None, "versions": _versions(),
            "sha256": _sha256(final)}
    sidecar.write_text(json.dumps(meta, indent=1) + "\n")
    return final


def ort_session(file: Path, threads: int, spinning: bool = False) -> Any:
    """An ONNX Runtime CPU session with all graph optimisations, ``threads`` intra-op threads, and thread-pool
    spinning off by default: with other processes (renderers, RL workers) on the same cores, spinning workers
    steal the time the busy thread needs (measured in ``benchmarks/bench_encoder_floor.py``)."""
    try:
        import onnxruntime as ort
    except ImportError as e:
        raise FastPathError(f"the ort-* fast paths need onnxruntime: {FAST_EXTRA}") from e
    so = ort.SessionOptions()
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.intra_op_num_threads = int(threads)
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.add_session_config_entry("session.intra_op.allow_spinning", "1" if spinning else "0")
    return ort.InferenceSession(str(file), so, providers=["CPUExecutionProvider"])


def _probe(n: int, height: int, width: int) -> torch.Tensor:
    """A fixed batch of normalised-looking inputs (uniform in [-2, 2)), the same bytes on every machine."""
    raw = np.random.PCG64(20261222).random_raw(n * 3 * height * width)
    u = (np.asarray(raw, np.uint64) >> np.uint64(40)).astype(np.float64) * 2.0**-24
    return torch.from_numpy((4.0 * u - 2.0).astype(np.float32).reshape(n, 3, height, width))


def relative_error(a: torch.Tensor, b: torch.Tensor) -> float:
    """||a - b|| / ||b|| (Frobenius), in float64."""
    return float((a.double() - b.double()).norm() / b.double().norm().clamp_min(1e-30))


class FastPatchTokens:
    """Patch tokens ``(N, h*w, D)`` of a frozen timm ViT through one of :data:`FAST_PATHS`.

    ``model``/``num_prefix_tokens``/``fingerprint``: the encoder's timm module, its prefix-token count and weights
    fingerprint (which keys the ONNX cache); ``threads``: ONNX Runtime intra-op threads (default: torch's count now);
    ``root``: the ONNX cache (default :func:`cache_dir`); ``verify``: check each new grid's tokens against the eager
    model on a probe batch (float32: :data:`FP32_VERIFY_REL`; int8: :func:`int8_relative_error_bound`).
    Sessions are made per image grid on first use; the batch size is free.
    """

    def __init__(self, model: torch.nn.Module, num_prefix_tokens: int, fingerprint: str, path: str = "ort-int8",
                 threads: int | None = None, root: Path | None = None, verify: bool = True,
                 spinning: bool = False, preprocess: Callable[[np.ndarray], torch.Tensor] | None = None,
                 patch_size: int = 16) -> None:
        self.path = check_fast_path(path)
        self.module = PatchTokens(model, num_prefix_tokens).eval()
        self.fingerprint, self.root, self.verify, self.spinning = fingerprint, root, verify, spinning
        self.threads = int(threads or torch.get_num_threads())
        self.depth = len(getattr(model, "blocks", ())) or 1
        self.patch_size, self._preprocess = int(patch_size), preprocess
        self._sessions: dict[tuple[int, int], Any] = {}
        self.checks: dict[str, float] = {}  # "HxW" -> relative error of the probe batch against eager

    @classmethod
    def from_encoder(cls, encoder: Any, path: str = "ort-int8", **kwargs: Any) -> FastPatchTokens:
        """The backend for an :class:`~rewarding_dino_gym.model.encoders.ImageEncoder` (CPU only)."""
        if getattr(encoder, "device", torch.device("cpu")).type != "cpu":
            raise FastPathError(f"fast inference paths are for the CPU; this encoder is on {encoder.device}")
        return cls(encoder.model, encoder.num_prefix_tokens, encoder.fingerprint, path,
                   preprocess=encoder.preprocess, patch_size=encoder.patch_size, **kwargs)

    def prepare(self, height: int, width: int) -> None:
        """Make (export when not cached, load, check) the session of an image grid now rather than on first use.

        Args:
            height: the image height in pixels.
            width: the image width in pixels.

        Raises:
            FastPathError: a missing library, or tokens that fail the probe check.
        """
        if self.path != "eager-fp32":
            self._session(int(height), int(width))

    def _session(self, height: int, width: int) -> Any:
        key = (height, width)
        if key not in self._sessions:
            file = artifact(self.module, self.fingerprint, self.path, height, width, self.root)
            sess = ort_session(file, self.threads, self.spinning)
            if self.verify:
                self._check(sess, height, width)
            self._sessions[key] = sess
        return self._sessions[key]

    def _check(self, sess: Any, height: int, width: int) -> None:
        x = _probe(2, height, width)
        with torch.inference_mode():
            ref = self.module(x)
        err = relative_error(torch.from_numpy(sess.run(None, {"x": x.numpy()})[0]), ref)
        bound = int8_relative_error_bound(self.depth) if self.path == "ort-int8" else FP32_VERIFY_REL
        self.checks[f"{height}x{width}"] = err
        if not err <= bound:
            raise FastPathError(f"{self.path} tokens differ from the eager model's by {err:.3g} (relative) on the "
                                f"probe batch, above {bound:.3g}: a broken export; delete {self.root or cache_dir()} "
                                "entries of this fingerprint or use eager-fp32")

    def tokens(self, x: torch.Tensor) -> torch.Tensor:
        """Patch tokens for normalised float32 ``(N, 3, H, W)`` CPU input (``ImageEncoder.preprocess``'s output)."""
        if self.path == "eager-fp32":
            with torch.inference_mode():
                return self.module(x).float()
        sess = self._session(int(x.shape[2]), int(x.shape[3]))
        return torch.from_numpy(sess.run(None, {"x": x.float().contiguous().numpy()})[0])

    def encode(self, images: np.ndarray) -> tuple[torch.Tensor, tuple[int, int]]:
        """As ``ImageEncoder.encode``: tokens and grid for uint8 ``(N, H, W, 3)`` (needs ``preprocess``)."""
        if self._preprocess is None:
            raise FastPathError("encode needs the encoder's preprocess; build with FastPatchTokens.from_encoder")
        x = self._preprocess(images)
        return self.tokens(x), (images.shape[1] // self.patch_size, images.shape[2] // self.patch_size)

    def describe(self) -> dict[str, Any]:
        """What a feature cache or report should record about the path that made its tokens."""
        d: dict[str, Any] = {"path": self.path, "recipe": FAST_RECIPE, "threads": self.threads}
        if self.path != "eager-fp32":
            d.update(opset=OPSET, int8=INT8_RECIPE if self.path == "ort-int8" else None, versions=_versions(),
                     checks=dict(self.checks))
        return d


def thread_matched(current: FastPatchTokens | None, encoder: Any, path: str = "ort-int8") -> FastPatchTokens:
    """``current`` while its ONNX Runtime thread count is torch's, else a new backend with torch's count (the
    ONNX files stay cached on disk: a rebuild loads and checks them again, it does not export).

    Args:
        current: the backend in use; None: none yet.
        encoder: the :class:`~rewarding_dino_gym.model.encoders.ImageEncoder` it runs.
        path: the path of a new backend.

    Returns:
        A backend whose ``threads`` is ``torch.get_num_threads()``.
    """
    threads = torch.get_num_threads()
    if current is None or current.threads != threads or current.path != path:
        return FastPatchTokens.from_encoder(encoder, path, threads=threads)
    return current
