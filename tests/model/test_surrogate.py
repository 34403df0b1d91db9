"""The surrogate's weights are the same bytes on every CPU instruction set and thread count (golden fingerprints),
for every encoder family, each by its own rules."""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
import torch

from rewarding_dino_gym.model.encoders import ImageEncoder
from rewarding_dino_gym.model.families import dinov2, dinov3
from rewarding_dino_gym.model.surrogate import SurrogateRecipeError, portable_uniform, surrogate_state_dict

SURROGATE_RECIPE = dinov3.SURROGATE_RECIPE
# DINOv3 recipe v2, vit_small_patch16_dinov3, seed 0. A change here means every shipped surrogate head stops loading:
# bump the family's SURROGATE_RECIPE, retrain and re-ship instead of editing these.
GOLDEN_S16_224 = "ff4bbce6d8c3c5b4"
GOLDEN_S16_64 = "f6ea72623a53e605"  # the cpu-24task (default) head's encoder: full depth at 64 px
GOLDEN_S16D4_64 = "6344ebee40ddf4f3"  # the RL grid's (default) head's encoder: 4 blocks at 64 px
# (image size, encoder depth) -> fingerprint of every shipped head's encoder
GOLDEN_S16 = {(224, 12): GOLDEN_S16_224, (64, 12): GOLDEN_S16_64, (64, 4): GOLDEN_S16D4_64}
GOLDEN_TINY_32 = "c5730efff5ca4fe5"  # depth 1, 32 px: the test suite's encoder
GOLDEN_UNIFORM_SHA = "e73653e95f58fa42"
# DINOv2 recipe v1, vit_small_patch14_dinov2, seed 0 (weights built at the 37x37 grid whatever the image size)
DINOV2 = "vit_small_patch14_dinov2.lvd142m"
GOLDEN_DINOV2_S14_224 = "100fca8923b47b48"
GOLDEN_DINOV2_TINY_56 = "1c12f717130352e2"  # depth 1, 56 px

_PROBE = """
import json, sys, warnings
import torch
warnings.simplefilter("ignore")
from rewarding_dino_gym.model.encoders import ImageEncoder
out = {"capability": torch.backends.cpu.get_cpu_capability()}
for threads in (1, 2):
    torch.set_num_threads(threads)
    out[f"s16_224_t{threads}"] = ImageEncoder(weights="random", image_size=224).fingerprint
    out[f"s16_64_t{threads}"] = ImageEncoder(weights="random", image_size=64).fingerprint
    out[f"s16d4_64_t{threads}"] = ImageEncoder(weights="random", image_size=64, model_kwargs={"depth": 4}).fingerprint
    out[f"tiny_32_t{threads}"] = ImageEncoder(weights="random", image_size=32, model_kwargs={"depth": 1}).fingerprint
    out[f"v2_224_t{threads}"] = ImageEncoder(DINOV2, weights="random", image_size=224).fingerprint
    out[f"v2_tiny_56_t{threads}"] = ImageEncoder(DINOV2, weights="random", image_size=56,
                                                 model_kwargs={"depth": 1}).fingerprint
print("RESULT " + json.dumps(out))
"""


def _probe(capability: str | None) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k != "ATEN_CPU_CAPABILITY"}
    if capability:
        env["ATEN_CPU_CAPABILITY"] = capability
    code = f"DINOV2 = {DINOV2!r}\n" + _PROBE
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr[-3000:]
    line = [x for x in res.stdout.splitlines() if x.startswith("RESULT ")][-1]
    return json.loads(line[len("RESULT "):])


@pytest.mark.parametrize("capability", ["default", "avx2", None], ids=["default", "avx2", "best"])
def test_fingerprint_is_identical_across_cpu_capabilities_and_threads(capability):
    out = _probe(capability)
    if capability:
        assert capability != "default" or out["capability"] == "DEFAULT"  # the kernels really were switched
    for threads in (1, 2):
        assert out[f"s16_224_t{threads}"] == GOLDEN_S16_224, out
        assert out[f"s16_64_t{threads}"] == GOLDEN_S16_64, out
        assert out[f"s16d4_64_t{threads}"] == GOLDEN_S16D4_64, out
        assert out[f"tiny_32_t{threads}"] == GOLDEN_TINY_32, out
        assert out[f"v2_224_t{threads}"] == GOLDEN_DINOV2_S14_224, out
        assert out[f"v2_tiny_56_t{threads}"] == GOLDEN_DINOV2_TINY_56, out


def test_in_process_fingerprint_matches_golden(tiny_encoder):
    assert tiny_encoder.fingerprint == GOLDEN_TINY_32
    assert tiny_encoder.surrogate_recipe == SURROGATE_RECIPE == 2
    assert tiny_encoder.describe()["surrogate_recipe"] == SURROGATE_RECIPE
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v2 = ImageEncoder(DINOV2, weights="random", image_size=56, model_kwargs={"depth": 1})
    assert v2.fingerprint == GOLDEN_DINOV2_TINY_56 and v2.surrogate_recipe == dinov2.SURROGATE_RECIPE == 1


def test_portable_uniform_bytes_range_and_std():
    stream = dinov3.FAMILY.surrogate_stream
    a = portable_uniform(0, "blocks.0.attn.qkv.weight", (1000, 100), 0.5, stream=stream)
    assert a.dtype == np.float32 and a.shape == (1000, 100)
    assert hashlib.sha256(a.tobytes()).hexdigest()[:16] == GOLDEN_UNIFORM_SHA
    assert np.abs(a).max() < 0.5 and abs(a.mean()) < 0.005
    assert abs(a.std() - 0.5 / np.sqrt(3)) < 0.002
    assert not np.array_equal(a, portable_uniform(0, "blocks.0.attn.proj.weight", (1000, 100), 0.5, stream=stream))
    assert not np.array_equal(a, portable_uniform(1, "blocks.0.attn.qkv.weight", (1000, 100), 0.5, stream=stream))
    other_family = portable_uniform(0, "blocks.0.attn.qkv.weight", (1000, 100), 0.5,
                                    stream=dinov2.FAMILY.surrogate_stream)
    assert not np.array_equal(a, other_family)  # one parameter name, two families: two streams


def test_recipe_scales_follow_timm_init():
    import timm

    model = timm.create_model("vit_small_patch16_dinov3", pretrained=False, num_classes=0, depth=2)
    state = surrogate_state_dict(model, seed=0, family=dinov3.FAMILY)
    assert set(state) == {n for n, _ in model.named_parameters()}
    torch.testing.assert_close(state["blocks.0.norm1.weight"], torch.ones(384))
    torch.testing.assert_close(state["blocks.1.mlp.fc1.bias"], torch.zeros(1536))
    torch.testing.assert_close(state["blocks.0.gamma_1"], torch.full((384,), 1e-5))
    assert abs(float(state["blocks.0.attn.qkv.weight"].std()) - 0.02) < 5e-4
    assert abs(float(state["blocks.1.mlp.fc2.weight"].std()) - 0.02 / 2) < 5e-4  # fix_init: / sqrt(2 * 2)
    bound = 1 / np.sqrt(3 * 16 * 16)
    assert float(state["patch_embed.proj.weight"].abs().max()) <= bound
    # the timm model itself is left as it was
    assert not torch.equal(model.blocks[0].attn.qkv.weight, state["blocks.0.attn.qkv.weight"])


def test_dinov2_rules_follow_timm_vit_init():
    import timm

    model = timm.create_model("vit_small_patch14_dinov2", pretrained=False, num_classes=0, depth=2)
    state = surrogate_state_dict(model, seed=0, family=dinov2.FAMILY)
    assert set(state) == {n for n, _ in model.named_parameters()}
    torch.testing.assert_close(state["blocks.1.ls2.gamma"], torch.full((384,), 1e-5))  # ViT's LayerScale, not Eva's
    torch.testing.assert_close(state["blocks.0.attn.qkv.bias"], torch.zeros(1152))
    assert state["pos_embed"].shape == (1, 37 * 37 + 1, 384)  # the checkpoints' grid at any image size
    assert abs(float(state["pos_embed"].std()) - 0.02) < 5e-4
    assert float(state["cls_token"].abs().max()) < 2e-6  # timm's ViT: std 1e-6
    assert abs(float(state["blocks.1.mlp.fc2.weight"].std()) - 0.02) < 5e-4  # no fix-init depth scaling in a ViT
    bound = 1 / np.sqrt(3 * 14 * 14)
    assert float(state["patch_embed.proj.weight"].abs().max()) <= bound


def test_unknown_parameter_is_refused_not_left_to_torch():
    class Odd(torch.nn.Module):
        def __init__(self) -> None:
            super().__init__()
            self.mystery = torch.nn.Parameter(torch.zeros(3))

    for family in (dinov3.FAMILY, dinov2.FAMILY):
        with pytest.raises(SurrogateRecipeError, match=rf"{family.title} surrogate recipe v\d has no rule for "
                                                       rf"parameter 'mystery'.*families/{family.name}.py"):
            surrogate_state_dict(Odd(), seed=0, family=family)


def test_surrogate_tokens_are_informative(tiny_encoder):
    """The random-init features still tell images apart (the surrogate is usable for pipeline checks)."""
    rng = np.random.default_rng(0)
    imgs = rng.integers(0, 256, (4, 32, 32, 3), dtype=np.uint8)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        tokens, _ = tiny_encoder.encode(imgs)
    assert torch.isfinite(tokens).all()
    flat = tokens.flatten(1)
    assert float((flat[0] - flat[1]).norm() / flat[0].norm()) > 0.05


def test_other_seed_other_weights():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        enc = ImageEncoder(weights="random", image_size=32, seed=1, model_kwargs={"depth": 1})
    assert enc.fingerprint != GOLDEN_TINY_32
