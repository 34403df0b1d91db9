"""DINOv3 weight formats against implementations that are not ours: transformers' DINOv3ViTModel, Meta's key list
(tests/data, from Meta's public model definition), the hub's cache layout offline, and clear refusals."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from rewarding_dino_gym.hub.repo_ids import HubRepoIdError, hub_repo
from rewarding_dino_gym.model.encoders import ImageEncoder
from rewarding_dino_gym.model.families import WeightsFormatError
from tests.hub_cache import lay_out_hub_cache

NAME = "vit_small_patch16_dinov3.lvd1689m"
META_KEYS = Path(__file__).parents[1] / "data" / "dinov3_meta_vits16_keys.json"
HF_REPO = "facebook/dinov3-vits16-pretrain-lvd1689m"


def tiny_transformers(bias: bool, seed: int = 0):
    """A randomly initialised transformers DINOv3ViTModel: ViT-S/16 width, one block, 4 registers."""
    from transformers import DINOv3ViTConfig, DINOv3ViTModel

    torch.manual_seed(seed)
    cfg = DINOv3ViTConfig(num_hidden_layers=1, num_register_tokens=4, query_bias=bias, value_bias=bias,
                          layerscale_value=0.7)
    model = DINOv3ViTModel(cfg).eval()
    with torch.no_grad():  # transformers initialises biases to zero: make every one show in the output
        for name, p in model.named_parameters():
            if name.endswith("bias"):
                p.normal_(0.0, 0.05)
    return model


def images(n: int, h: int, w: int, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (n, h, w, 3), dtype=np.uint8)


def encoder(weights: str | Path, **kwargs) -> ImageEncoder:
    return ImageEncoder(NAME, weights=str(weights), image_size=32, model_kwargs={"depth": 1, **kwargs})


@pytest.mark.parametrize("bias", [False, True])
def test_transformers_save_pretrained_matches_its_forward(tmp_path, bias):
    hf = tiny_transformers(bias)
    hf.save_pretrained(tmp_path / "hf")
    enc = encoder(tmp_path / "hf", **({"qkv_bias": True} if bias else {}))
    assert enc.load_report.format == "transformers" and enc.load_report.dropped == ["embeddings.mask_token"]
    for imgs in (images(2, 32, 32), images(2, 48, 32, seed=1)):  # square and not
        with torch.no_grad():
            ref = hf(pixel_values=enc.preprocess(imgs)).last_hidden_state[:, 1 + 4:]
        ours = enc.encode(imgs)[0]
        assert ours.shape == ref.shape
        assert float((ours - ref).abs().max()) < 1e-5
    # the bare safetensors file loads alike, to the same weights (one fingerprint per weights, any format)
    assert encoder(tmp_path / "hf" / "model.safetensors", **({"qkv_bias": True} if bias else {})).fingerprint \
        == enc.fingerprint


def test_transformers_nonzero_bias_needs_the_biased_architecture(tmp_path):
    tiny_transformers(bias=True).save_pretrained(tmp_path / "hf")
    with pytest.raises(WeightsFormatError, match=r"q_proj.bias is not zero.*qkv_bias': True"):
        encoder(tmp_path / "hf")


def test_transformers_config_must_match_the_architecture(tmp_path):
    tiny_transformers(bias=False).save_pretrained(tmp_path / "hf")
    with pytest.raises(WeightsFormatError, match=r"num_hidden_layers.*\(1, 2\)"):
        encoder(tmp_path / "hf", depth=2)
    cfg = json.loads((tmp_path / "hf" / "config.json").read_text())
    (tmp_path / "hf" / "config.json").write_text(json.dumps({**cfg, "model_type": "vit"}))
    with pytest.raises(WeightsFormatError, match="'vit' model, not dinov3_vit"):
        encoder(tmp_path / "hf")


def meta_state(seed: int = 0, q_bias: float = 0.0) -> dict[str, torch.Tensor]:
    """Random tensors under Meta's own ViT-S/16 key names and shapes (the released biases are zero)."""
    keys = json.loads(META_KEYS.read_text())["keys"]
    g = torch.Generator().manual_seed(seed)
    sd = {k: 0.05 * torch.randn(shape, generator=g) for k, shape in keys.items()}
    for k in keys:
        if k.endswith("qkv.bias_mask"):
            sd[k] = torch.cat([torch.ones(384), torch.zeros(384), torch.ones(384)])
        elif k.endswith("qkv.bias"):
            sd[k] = torch.cat([torch.full((384,), q_bias), torch.randn(384, generator=g), torch.zeros(384)])
    return sd


@pytest.mark.parametrize("suffix", [".pth", ".safetensors"])
def test_meta_checkpoint_every_key_consumed_or_knowingly_dropped(tmp_path, suffix):
    sd = meta_state()
    assert {"storage_tokens", "blocks.11.ls2.gamma", "rope_embed.periods"} <= set(sd)  # Meta's names
    path = tmp_path / f"dinov3_vits16{suffix}"
    torch.save(sd, path) if suffix == ".pth" else save_file(sd, str(path))
    enc = ImageEncoder(NAME, weights=str(path), image_size=32)
    rep = enc.load_report
    expected_dropped = {"mask_token", "rope_embed.periods"} | {f"blocks.{i}.attn.qkv.{n}" for i in range(12)
                                                               for n in ("bias", "bias_mask")}
    assert rep.format == "meta" and set(rep.dropped) == expected_dropped
    loaded = enc.model.state_dict()
    rename = {"storage_tokens": "reg_token", "ls1.gamma": "gamma_1", "ls2.gamma": "gamma_2"}
    consumed = 0
    for k, v in sd.items():
        if k in expected_dropped:
            continue
        name = k
        for a, b in rename.items():
            name = name.replace(a, b)
        torch.testing.assert_close(loaded[name], v, msg=f"Meta key {k} not loaded as {name}")
        consumed += 1
    assert consumed + len(expected_dropped) == len(sd) and consumed == len(loaded)


def test_meta_nonzero_bias_is_refused_or_kept(tmp_path):
    torch.save(meta_state(q_bias=0.1), tmp_path / "biased.pth")
    with pytest.raises(WeightsFormatError, match="qkv.bias is not zero"):
        ImageEncoder(NAME, weights=str(tmp_path / "biased.pth"), image_size=32)
    enc = ImageEncoder(NAME, weights=str(tmp_path / "biased.pth"), image_size=32, model_kwargs={"qkv_bias": True})
    torch.testing.assert_close(enc.model.blocks[3].attn.q_bias, torch.full((384,), 0.1))


def test_unknown_formats_are_refused_with_the_formats_named(tmp_path):
    save_file({"encoder.layers.0.weight": torch.zeros(2, 2)}, str(tmp_path / "clip.safetensors"))
    with pytest.raises(WeightsFormatError, match="DINOv3 weights must be.*Meta's original.*transformers.*timm's"):
        encoder(tmp_path / "clip.safetensors")
    (tmp_path / "empty").mkdir()
    with pytest.raises(FileNotFoundError, match="no single weights file"):
        encoder(tmp_path / "empty")
    with pytest.raises(HubRepoIdError, match="hf-hub:owner/name"):
        hub_repo("hf-hub:not a repo")
    assert hub_repo("hf-hub:facebook/x@v1") == ("facebook/x", "v1") and hub_repo("runs/x.pth") is None


@pytest.mark.filterwarnings("ignore::rewarding_dino_gym.model.encoders.SurrogateEncoderWarning")
def test_hub_sources_resolve_offline_from_the_cache(tmp_path):
    """weights='hub' (timm's repo) and 'hf-hub:<transformers repo>' load from a laid-out cache, HF_HUB_OFFLINE=1."""
    timm_file = tmp_path / "timm.safetensors"
    source = ImageEncoder(NAME, weights="random", image_size=32, seed=5, model_kwargs={"depth": 1})
    save_file({k: v.contiguous() for k, v in source.model.state_dict().items()}, str(timm_file))
    tiny_transformers(bias=False, seed=3).save_pretrained(tmp_path / "hf")
    hf_fingerprint = encoder(tmp_path / "hf").fingerprint
    cache = tmp_path / "hub"
    lay_out_hub_cache(cache, "timm/" + NAME, {"model.safetensors": timm_file.read_bytes()})
    lay_out_hub_cache(cache, HF_REPO, {n: (tmp_path / "hf" / n).read_bytes() for n in ("config.json",
                                                                                        "model.safetensors")})
    code = (f"from rewarding_dino_gym.model.encoders import ImageEncoder\n"
            f"for w in ('hub', 'hf-hub:{HF_REPO}'):\n"
            f"    print(ImageEncoder({NAME!r}, weights=w, image_size=32, model_kwargs={{'depth': 1}}).fingerprint)\n")
    env = {**os.environ, "HF_HUB_OFFLINE": "1", "HF_HUB_CACHE": str(cache), "HF_HOME": str(tmp_path / "home")}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.split() == [source.fingerprint, hf_fingerprint]
