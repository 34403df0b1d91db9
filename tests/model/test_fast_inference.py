"""Fast CPU inference paths (rewarding_dino_gym.model.fast_inference): ONNX Runtime tokens against the eager encoder.

The encoder here is the tiny surrogate (1 block, 32 px) with its layer-scales set to 1. The surrogate as built has
timm's layer-scale init of 1e-5, so its blocks move the tokens by ~1e-6 (relative) and any error made inside them
(a broken export of attention, int8 rounding) would pass every comparison unseen; at 1 the block is half the token.
"""

from __future__ import annotations

import collections
import shutil

import numpy as np
import pytest
import torch

pytest.importorskip("onnxruntime")
pytest.importorskip("onnx")
pytest.importorskip("onnxscript")

from rewarding_dino_gym.model import fast_inference as fi  # noqa: E402
from rewarding_dino_gym.model.encoders import ImageEncoder  # noqa: E402
from tests.conftest import TINY  # noqa: E402
from tests.synthetic import random_images, surrogate_encoder  # noqa: E402
from tests.tolerances import assert_float32_close  # noqa: E402

SIZE = 32


def _images(n: int, seed: int = 0) -> np.ndarray:
    return random_images(n, SIZE, seed)


def _encoder(layer_scale: float | None) -> ImageEncoder:
    return surrogate_encoder(SIZE, TINY, layer_scale)


@pytest.fixture(scope="module")
def stress_encoder() -> ImageEncoder:
    return _encoder(1.0)


@pytest.fixture(scope="module")
def onnx_root(tmp_path_factory: pytest.TempPathFactory):
    return tmp_path_factory.mktemp("onnx")


@pytest.fixture(scope="module")
def ort_fp32(stress_encoder: ImageEncoder, onnx_root) -> fi.FastPatchTokens:
    return fi.FastPatchTokens.from_encoder(stress_encoder, "ort-fp32", root=onnx_root, threads=1)


@pytest.fixture(scope="module")
def ort_int8(stress_encoder: ImageEncoder, onnx_root, ort_fp32: fi.FastPatchTokens) -> fi.FastPatchTokens:
    return fi.FastPatchTokens.from_encoder(stress_encoder, "ort-int8", root=onnx_root, threads=1)


def test_the_stress_encoder_makes_the_block_visible(stress_encoder: ImageEncoder) -> None:
    # what makes the comparisons below mean something: the block is a large part of the tokens
    plain = _encoder(None)
    a, _ = stress_encoder.encode(_images(2))
    b, _ = plain.encode(_images(2))
    assert fi.relative_error(a, b) > 0.1


@pytest.mark.parametrize("n", [1, 3])
def test_ort_fp32_tokens_equal_eager_within_float32_rounding(stress_encoder, ort_fp32, n: int) -> None:
    ref, grid = stress_encoder.encode(_images(n, seed=n))
    tokens, fast_grid = ort_fp32.encode(_images(n, seed=n))
    assert fast_grid == grid and tokens.shape == ref.shape == (n, 4, 384) and tokens.dtype == torch.float32
    # the same sums in another order: tests/tolerances.py's float32 bound (tokens are LayerNorm outputs, O(1))
    assert_float32_close(tokens.numpy(), ref.numpy())


def test_ort_int8_is_quantised_and_within_its_arithmetic_bound(stress_encoder, ort_int8, onnx_root) -> None:
    ref, _ = stress_encoder.encode(_images(4))
    tokens, _ = ort_int8.encode(_images(4))
    err = fi.relative_error(tokens, ref)
    # fast_inference.int8_relative_error_bound: 7-bit weights and 8-bit activations, ~0.012 per Linear, x2
    assert err <= fi.int8_relative_error_bound(1)
    assert err > 10 * fi.FP32_VERIFY_REL  # really int8: far above float32 reordering
    cos = torch.nn.functional.cosine_similarity(tokens.flatten(0, 1), ref.flatten(0, 1), dim=-1)
    assert float(cos.min()) > 1 - fi.int8_relative_error_bound(1) ** 2
    import onnx

    (file,) = onnx_root.glob(f"{stress_encoder.fingerprint}-32x32-ort-int8-r{fi.FAST_RECIPE}.onnx")
    ops = collections.Counter(n.op_type for n in onnx.load(str(file)).graph.node)
    # the block's four Linear layers (qkv, proj, fc1, fc2) are int8; attention's two matmuls and the patch
    # embedding's convolution stay float32
    assert ops["MatMulInteger"] == 4 and ops["DynamicQuantizeLinear"] == 4
    assert ops["MatMul"] == 2 and ops["Conv"] == 1
    assert ort_int8.describe()["int8"] == fi.INT8_RECIPE and "32x32" in ort_int8.describe()["checks"]


def test_eager_path_is_the_encoder_itself(stress_encoder) -> None:
    fast = fi.FastPatchTokens.from_encoder(stress_encoder, "eager-fp32")
    ref, grid = stress_encoder.encode(_images(2))
    tokens, fast_grid = fast.encode(_images(2))
    assert fast_grid == grid
    torch.testing.assert_close(tokens, ref, rtol=0, atol=0)
    assert fast.describe() == {"path": "eager-fp32", "recipe": fi.FAST_RECIPE, "threads": fast.threads}


def test_unknown_path_is_a_clear_error(stress_encoder) -> None:
    with pytest.raises(fi.FastPathError, match=r"unknown fast inference path 'ort-fp16'.*eager-fp32.*ort-int8"):
        fi.FastPatchTokens.from_encoder(stress_encoder, "ort-fp16")
    assert issubclass(fi.FastPathError, ValueError)


def test_cached_file_is_reused_and_a_torn_one_remade(stress_encoder, ort_fp32, onnx_root, tmp_path,
                                                     monkeypatch) -> None:
    name = f"{stress_encoder.fingerprint}-32x32-ort-fp32-r{fi.FAST_RECIPE}.onnx"
    good = tmp_path / "good.onnx"
    shutil.copy(onnx_root / name, good)
    exports = []

    def fake_export(module, height, width, out):  # the real export takes seconds; a copy of its output will do
        exports.append(out.name)
        shutil.copy(good, out)
        return out

    monkeypatch.setattr(fi, "export_onnx", fake_export)
    again = fi.FastPatchTokens.from_encoder(stress_encoder, "ort-fp32", root=onnx_root, threads=1)
    again.encode(_images(1))
    assert exports == []  # the sidecar's sha256 matched: loaded, not exported
    with open(onnx_root / name, "ab") as f:
        f.write(b"torn")
    torn = fi.FastPatchTokens.from_encoder(stress_encoder, "ort-fp32", root=onnx_root, threads=1)
    torn.encode(_images(1))
    assert exports == [name]


def test_a_graph_of_other_weights_fails_the_build_check(stress_encoder, ort_fp32, onnx_root) -> None:
    # the stress encoder's cached graph under a model whose blocks differ (layer-scale 1e-5): the probe check
    # against eager must refuse it rather than return another model's tokens
    plain = _encoder(None)
    liar = fi.FastPatchTokens(plain.model, plain.num_prefix_tokens, stress_encoder.fingerprint, "ort-fp32",
                              threads=1, root=onnx_root, preprocess=plain.preprocess)
    with pytest.raises(fi.FastPathError, match="differ from the eager model"):
        liar.encode(_images(1))
