"""Image/text encoders: token shapes, Meta-format checkpoints, fingerprints, input checks."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import torch

from rewarding_dino_gym.encoders import ImageEncoder, SurrogateEncoderWarning

from .conftest import TINY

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


def _to_meta_format(state: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Invert timm's eva checkpoint filter: the key layout of Meta's released DINOv3 files."""
    out: dict[str, torch.Tensor] = {}
    for k, v in state.items():
        k = k.replace("reg_token", "storage_tokens").replace("gamma_1", "ls1.gamma").replace("gamma_2", "ls2.gamma")
        out[k] = v.clone()
        if k.endswith("attn.qkv.weight"):
            # Meta's S/16 has a qkv bias that its bias_mask zeroes; timm's variant without qkv bias skips it.
            out[k.replace("weight", "bias")] = torch.zeros(v.shape[0])
            out[k.replace("qkv.weight", "qkv.bias_mask")] = torch.zeros(v.shape[0])
    out["mask_token"] = torch.zeros(1, state["cls_token"].shape[-1])
    out["rope_embed.periods"] = torch.arange(16, dtype=torch.float32)
    return out


@pytest.mark.parametrize("fmt", ["pth", "safetensors"])
def test_local_meta_checkpoint_loads_every_key(tmp_path, fmt):
    import timm
    from safetensors.torch import save_file

    torch.manual_seed(11)
    source = timm.create_model(NAME, pretrained=False, num_classes=0, **TINY).eval()
    with torch.no_grad():  # make every parameter distinctive so a silently skipped key would show
        for p in source.parameters():
            p.add_(torch.randn_like(p) * 0.02)
    meta = _to_meta_format(source.state_dict())
    assert "storage_tokens" in meta and "blocks.0.ls1.gamma" in meta
    path = tmp_path / f"dinov3_meta.{fmt}"
    if fmt == "pth":
        torch.save(meta, path)
    else:
        save_file({k: v.contiguous() for k, v in meta.items()}, str(path))
    enc = ImageEncoder(NAME + ".lvd1689m", weights=str(path), image_size=32, model_kwargs=TINY)
    assert not enc.surrogate
    loaded = enc.model.state_dict()
    for k, v in source.state_dict().items():
        torch.testing.assert_close(loaded[k], v, msg=f"key {k} not loaded")
    imgs = _images(2, 32, seed=5)
    with torch.no_grad():
        expected = source.forward_features(enc.preprocess(imgs))[:, 5:]
    torch.testing.assert_close(enc.encode(imgs)[0], expected)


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
