"""DINOv2 ViT-S/14 in every published format against an implementation that is not ours: transformers'
``Dinov2Model`` with the same random weights, Meta's key list (tests/model/data, from Meta's public model
definition), the hub caches laid out on disk offline, and refusals that name the family.

Tolerance: the patch tokens are compared with ``tests.tolerances.assert_float32_close`` (1e-4 of max(1, |value|)).
Both sides compute the same float32 network, summing the same dot products in an order their kernels choose
(timm's one fused qkv GEMM against transformers' three, attention over 1370 tokens at 518 px): reordering a
float32 sum of K terms moves it by ~sqrt(K) * 2**-24 of its terms' scale, and a 1-block ViT-S chains ~7 such
reductions of K <= 1536 (patch conv 588, qkv 384, attention 64 and 1370, proj 384, fc1 384, fc2 1536) between
LayerNorms that keep the scale O(1): 7 * sqrt(1536) * 2**-24 ~ 1.6e-5, so 1e-4 leaves a factor ~6 (measured
here: 0, the same kernels on both sides). A wrong mapping is far outside it: q and k swapped moves tokens by
> 1e-2 (checked below).

Interpolated sizes: the checkpoints hold position embeddings at 37x37 (518 px); at any other size both sides
resample them each forward pass, timm with antialiased bicubic (PyTorch's AA kernel, a = -0.5, PIL's) and
transformers with plain bicubic (a = -0.75), so they cannot agree there: with these random (rough) embeddings the
tokens differ by ~0.1 at 224 px and ~0.01 at 532 px (Meta's own model, which adds 0.1 to the scale factor, differs
from both alike). Given one rule (timm told to resample as transformers does), they agree to the same tolerance:
the rule is the only difference.
"""

from __future__ import annotations

import contextlib
import functools
import json
import os
import subprocess
import sys
import warnings
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import load_file, save_file

from rewarding_dino_gym.model.encoders import EncoderSpec, ImageEncoder
from rewarding_dino_gym.model.families import WeightsFormatError
from tests.hub_cache import lay_out_hub_cache, lay_out_torch_hub_cache
from tests.tolerances import assert_float32_close

NAME = "vit_small_patch14_dinov2.lvd142m"
HF_REPO = "facebook/dinov2-small"
META_KEYS = Path(__file__).parent / "data" / "dinov2_vits14_meta_keys.json"
NATIVE = 518  # 37 x 14: the checkpoints' position-embedding grid, where neither side interpolates


def reference(depth: int = 1, seed: int = 0):
    """A transformers ``Dinov2Model`` of dinov2-small's shape with ``depth`` blocks, every parameter randomised
    (biases, layer scales and norms included, so each one shows in the output)."""
    from transformers import Dinov2Config, Dinov2Model

    torch.manual_seed(seed)
    cfg = Dinov2Config(hidden_size=384, num_attention_heads=6, num_hidden_layers=depth, image_size=NATIVE,
                       patch_size=14)
    model = Dinov2Model(cfg).eval()
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.parameters():
            p.add_(0.05 * torch.randn(p.shape, generator=g))
    return model


def images(n: int, size: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, size, size, 3), dtype=np.uint8)


def encoder(weights: str | Path, size: int = NATIVE, depth: int = 1) -> ImageEncoder:
    return ImageEncoder(NAME, weights=str(weights), image_size=size, model_kwargs={"depth": depth})


@contextlib.contextmanager
def transformers_rule() -> Iterator[None]:
    """Inside the block, timm resamples position embeddings as transformers does: bicubic, no antialiasing."""
    import timm.models.vision_transformer as vit

    orig = vit.resample_abs_pos_embed
    vit.resample_abs_pos_embed = functools.partial(orig, antialias=False)
    try:
        yield
    finally:
        vit.resample_abs_pos_embed = orig


def patch_tokens(hf, enc: ImageEncoder, imgs: np.ndarray) -> torch.Tensor:
    """transformers' patch tokens for ``imgs`` preprocessed as ours are (the final LayerNorm's, class token off)."""
    with torch.no_grad():
        return hf(pixel_values=enc.preprocess(imgs)).last_hidden_state[:, 1:]


@pytest.fixture(scope="module")
def hf_dir(tmp_path_factory):
    """dinov2-small's layout as ``save_pretrained`` writes it, and the transformers model it came from."""
    hf = reference()
    path = tmp_path_factory.mktemp("hf") / "dinov2-small"
    hf.save_pretrained(path)
    return hf, path


def test_transformers_release_names_match_its_forward_at_the_native_size(hf_dir):
    hf, path = hf_dir
    keys = set(load_file(str(path / "model.safetensors")))
    assert "encoder.layer.0.attention.attention.query.weight" in keys  # the releases' names (5.27 still writes them)
    enc = encoder(path)
    assert enc.load_report.format == "transformers" and enc.load_report.dropped == ["embeddings.mask_token"]
    assert enc.spec.format == "transformers" and enc.spec.family == "dinov2"
    imgs = images(2, NATIVE)
    ours = enc.encode(imgs)[0]
    assert ours.shape == (2, 37 * 37, 384)
    assert_float32_close(ours, patch_tokens(hf, enc, imgs))


def test_transformers_527_names_load_to_the_same_weights(hf_dir, tmp_path):
    hf, path = hf_dir
    sd = {k: v.contiguous() for k, v in hf.state_dict().items()}
    assert "encoder.layer.0.attention.q_proj.weight" in sd  # transformers 5.27's own attention names
    save_file(sd, str(tmp_path / "new_names.safetensors"))
    assert encoder(tmp_path / "new_names.safetensors").fingerprint == encoder(path).fingerprint


def test_the_tolerance_catches_a_wrong_mapping(hf_dir, tmp_path):
    hf, path = hf_dir
    sd = load_file(str(path / "model.safetensors"))
    q, k = "encoder.layer.0.attention.attention.query.weight", "encoder.layer.0.attention.attention.key.weight"
    sd[q], sd[k] = sd[k], sd[q]
    save_file(sd, str(tmp_path / "swapped.safetensors"))
    enc, imgs = encoder(tmp_path / "swapped.safetensors"), images(1, 112)
    with transformers_rule():
        assert float((enc.encode(imgs)[0] - patch_tokens(hf, enc, imgs)).abs().max()) > 1e-2


@pytest.mark.parametrize("size", [224, 56])
def test_interpolated_sizes_differ_by_the_resampling_rule_only(hf_dir, size):
    hf, path = hf_dir
    enc, imgs = encoder(path, size), images(2, size, seed=1)
    ref = patch_tokens(hf, enc, imgs)
    own_rules = float((enc.encode(imgs)[0] - ref).abs().max())
    assert own_rules > 1e-3  # antialiased (timm) vs plain (transformers) bicubic: they cannot agree here
    with transformers_rule():
        assert_float32_close(enc.encode(imgs)[0], ref)


def meta_state(seed: int = 0, depth: int = 12) -> dict[str, torch.Tensor]:
    """Random tensors under Meta's own ViT-S/14 key names and shapes (blocks >= depth left out)."""
    keys = json.loads(META_KEYS.read_text())["keys"]
    g = torch.Generator().manual_seed(seed)
    return {k: 0.05 * torch.randn(shape, generator=g) for k, shape in keys.items()
            if not k.startswith("blocks.") or int(k.split(".")[1]) < depth}


def meta_to_transformers(sd: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
    """Meta's names -> ``Dinov2Model``'s, after transformers' own convert_dinov2_to_hf.py (create_rename_keys,
    read_in_q_k_v): the test's mapping, independent of the library's (which goes through timm)."""
    top = {"cls_token": "embeddings.cls_token", "mask_token": "embeddings.mask_token",
           "pos_embed": "embeddings.position_embeddings", "norm.weight": "layernorm.weight",
           "norm.bias": "layernorm.bias", "patch_embed.proj.weight": "embeddings.patch_embeddings.projection.weight",
           "patch_embed.proj.bias": "embeddings.patch_embeddings.projection.bias"}
    block = {"ls1.gamma": "layer_scale1.lambda1", "ls2.gamma": "layer_scale2.lambda1",
             "attn.proj": "attention.output.dense"}
    out = {}
    for k, v in sd.items():
        if k in top:
            out[top[k]] = v
            continue
        _, i, rest = k.split(".", 2)
        if rest.startswith("attn.qkv."):
            for name, part in zip(("query", "key", "value"), v.chunk(3, 0)):
                out[f"encoder.layer.{i}.attention.attention.{name}.{rest.rsplit('.', 1)[1]}"] = part
            continue
        for a, b in block.items():
            rest = rest.replace(a, b)
        out[f"encoder.layer.{i}.{rest}"] = v
    return out


def test_torch_hub_checkpoint_every_key_consumed_or_knowingly_dropped(tmp_path):
    sd = meta_state()
    assert {"mask_token", "pos_embed", "blocks.11.ls2.gamma"} <= set(sd) and sd["pos_embed"].shape == (1, 1370, 384)
    torch.save(sd, tmp_path / "dinov2_vits14_pretrain.pth")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        enc = ImageEncoder(NAME, weights=str(tmp_path / "dinov2_vits14_pretrain.pth"), image_size=224)
    assert enc.load_report.format == "torch-hub" and enc.load_report.dropped == ["mask_token"]
    loaded = enc.model.state_dict()
    assert set(loaded) == set(sd) - {"mask_token"}  # timm's names are Meta's
    for k, v in loaded.items():
        torch.testing.assert_close(v, sd[k], rtol=0, atol=0, msg=f"Meta key {k}")


def test_torch_hub_checkpoint_matches_transformers_forward(tmp_path):
    from transformers import Dinov2Model

    sd = meta_state(seed=2, depth=1)
    torch.save(sd, tmp_path / "dinov2_vits14_pretrain.pth")
    reference().config.save_pretrained(tmp_path / "hf")  # the release's names, read by transformers' own renames
    renamed = {k: v.contiguous() for k, v in meta_to_transformers(sd).items()}
    save_file(renamed, str(tmp_path / "hf" / "model.safetensors"))
    hf, info = Dinov2Model.from_pretrained(tmp_path / "hf", output_loading_info=True)
    assert not any(info.values()), info  # every tensor placed, none left over
    enc, imgs = encoder(tmp_path / "dinov2_vits14_pretrain.pth"), images(1, NATIVE, seed=2)
    assert_float32_close(enc.encode(imgs)[0], patch_tokens(hf, enc, imgs))


@pytest.mark.filterwarnings("ignore::rewarding_dino_gym.common.warning_types.SurrogateEncoderWarning")
def test_hub_sources_resolve_offline_from_the_caches(hf_dir, tmp_path):
    """weights='hub' (timm's repo), 'hf-hub:facebook/dinov2-small' and 'torch-hub' load offline from caches laid
    out on disk (HF_HUB_OFFLINE=1), each to the fingerprint of the same weights read from a local file."""
    hf, path = hf_dir
    timm_file = tmp_path / "timm.safetensors"
    source = ImageEncoder(NAME, weights="random", image_size=56, seed=5, model_kwargs={"depth": 1})
    save_file({k: v.contiguous() for k, v in source.model.state_dict().items()}, str(timm_file))
    sd = meta_state(seed=4, depth=1)
    torch.save(sd, tmp_path / "meta.pth")
    want = [encoder(timm_file, 56).fingerprint, encoder(path, 56).fingerprint, encoder(tmp_path / "meta.pth", 56)
            .fingerprint]
    assert want[0] == source.fingerprint and encoder(timm_file, 56).spec.format == "timm"
    cache = tmp_path / "hub"
    lay_out_hub_cache(cache, "timm/" + NAME, {"model.safetensors": timm_file.read_bytes()})
    lay_out_hub_cache(cache, HF_REPO, {n: (path / n).read_bytes() for n in ("config.json", "model.safetensors")})
    torch_home = lay_out_torch_hub_cache(tmp_path / "torch", {"dinov2_vits14_pretrain.pth":
                                                              (tmp_path / "meta.pth").read_bytes()})
    code = (f"from rewarding_dino_gym.model.encoders import ImageEncoder\n"
            f"for w in ('hub', 'hf-hub:{HF_REPO}', 'torch-hub'):\n"
            f"    e = ImageEncoder({NAME!r}, weights=w, image_size=56, model_kwargs={{'depth': 1}})\n"
            f"    print(e.fingerprint, e.format)\n")
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HUB_CACHE": str(cache), "HF_HOME": str(tmp_path / "home"),
           "TORCH_HOME": str(torch_home)}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split() == [want[0], "timm", want[1], "transformers", want[2], "torch-hub"]


def test_patch14_sizes_are_accepted_and_recorded():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for size in (56, 112, 224):
            enc = ImageEncoder(NAME, weights="random", image_size=size, model_kwargs={"depth": 1})
            tokens, grid = enc.encode(images(1, size))
            assert grid == (size // 14, size // 14) and tokens.shape == (1, (size // 14) ** 2, 384)
            spec = EncoderSpec.from_dict(enc.describe())
            assert (spec.family, spec.image_size, spec.patch_size, spec.format) == ("dinov2", size, 14, "surrogate")
    for bad, near in ((64, r"\[56, 70\]"), (100, r"\[98, 112\]")):
        with pytest.raises(ValueError, match=rf"image_size={bad} is not a multiple of the patch size 14.*{near}"):
            EncoderSpec(name=NAME, image_size=bad)


def test_another_familys_weights_are_refused_naming_the_encoder_they_fit(hf_dir, tmp_path):
    _, path = hf_dir
    with pytest.raises(WeightsFormatError, match=r"holds DINOv2 weights \(transformers format\), but the encoder "
                                                 r"is DINOv3.*--encoder vit_small_patch14_dinov2.lvd142m"):
        ImageEncoder(weights=str(path), image_size=32, model_kwargs={"depth": 1})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v3 = ImageEncoder(weights="random", image_size=32, model_kwargs={"depth": 1})
    save_file({k: v.contiguous() for k, v in v3.model.state_dict().items()}, str(tmp_path / "v3.safetensors"))
    with pytest.raises(WeightsFormatError, match=r"holds DINOv3 weights \(timm format\), but the encoder is DINOv2"):
        encoder(tmp_path / "v3.safetensors", 56)


def test_transformers_config_must_be_dinov2_and_match_the_architecture(hf_dir, tmp_path):
    _, path = hf_dir
    with pytest.raises(WeightsFormatError, match=r"num_hidden_layers.*\(1, 2\)"):
        encoder(path, depth=2)
    other = tmp_path / "other"
    other.mkdir()
    (other / "model.safetensors").write_bytes((path / "model.safetensors").read_bytes())
    (other / "config.json").write_text(json.dumps({**json.loads((path / "config.json").read_text()),
                                                    "model_type": "dinov3_vit"}))
    with pytest.raises(WeightsFormatError, match="'dinov3_vit' model, not dinov2"):
        encoder(other)
