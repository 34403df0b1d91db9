"""Image/text encoders: token shapes, fingerprints, input checks (weight formats: test_dinov3_weights.py)."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from rewarding_dino_gym.model.encoders import ImageEncoder, SurrogateEncoderWarning
from tests.conftest import TINY

NAME = "vit_small_patch16_dinov3"


def _images(n, size, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (n, size, size, 3), dtype=np.uint8)


@pytest.mark.parametrize("size", [32, 64])
def test_patch_tokens_drop_prefix_tokens(tiny_encoder, size):
    imgs = _images(2, size)
    tokens, grid = tiny_encoder.encode(imgs)
    assert grid == (size // 16, size // 16)
    assert tokens.shape == (2, (size // 16) ** 2, 384) and tokens.dtype == torch.float32
    with torch.no_grad():
        full = tiny_encoder.model.forward_features(tiny_encoder.preprocess(imgs))
    assert full.shape[1] == tokens.shape[1] + 5  # 1 cls + 4 registers removed
    torch.testing.assert_close(tokens, full[:, 5:])


def test_surrogate_is_seeded_and_warns():
    with pytest.warns(SurrogateEncoderWarning, match="NOT pretrained"):
        a = ImageEncoder(weights="random", image_size=32, seed=3, model_kwargs=TINY)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        b = ImageEncoder(weights="random", image_size=32, seed=3, model_kwargs=TINY)
        c = ImageEncoder(weights="random", image_size=32, seed=4, model_kwargs=TINY)
        d = ImageEncoder(weights="random", image_size=64, seed=3, model_kwargs=TINY)
    assert a.surrogate and a.fingerprint == b.fingerprint
    assert c.fingerprint != a.fingerprint and d.fingerprint != a.fingerprint


def test_missing_weights_file_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="does not exist.*hub"):
        ImageEncoder(weights=str(tmp_path / "nope.pth"), image_size=32, model_kwargs=TINY)


def test_bad_images_raise_clear_errors(tiny_encoder):
    with pytest.raises(TypeError, match="uint8"):
        tiny_encoder.encode(np.zeros((1, 32, 32, 3), np.float32))
    with pytest.raises(ValueError, match=r"\(N, H, W, 3\)"):
        tiny_encoder.encode(np.zeros((1, 32, 32, 4), np.uint8))
    with pytest.raises(ValueError, match="multiples of the patch size 16"):
        tiny_encoder.encode(np.zeros((1, 40, 40, 3), np.uint8))
    with pytest.raises(ValueError, match="multiple of the patch size"):
        ImageEncoder(weights="random", image_size=40, model_kwargs=TINY)


def test_bf16_autocast_is_close(tiny_encoder):
    imgs = _images(2, 32, seed=2)
    ref = tiny_encoder.encode(imgs)[0]
    tiny_encoder.bf16 = True
    try:
        fast = tiny_encoder.encode(imgs)[0]
    finally:
        tiny_encoder.bf16 = False
    assert fast.dtype == torch.float32
    assert (fast - ref).abs().mean() / ref.abs().mean() < 0.05


def test_text_encoder_caches_and_rejects_empty(text_encoder):
    e = text_encoder.embed(["open the drawer", "close the drawer"])
    assert e.shape == (2, 384) and e.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(e, axis=1), 1.0, atol=1e-5)
    assert not np.allclose(e[0], e[1])
    assert "open the drawer" in text_encoder._cache
    with pytest.raises(ValueError, match="non-empty"):
        text_encoder.embed(["  "])
