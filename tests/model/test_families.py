"""Encoder families are plug-ins: the registry finds a model's family, each family brings its hub ids and default
weights source, and a family registered from outside works through the whole encoder with no other change."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from rewarding_dino_gym.model import families
from rewarding_dino_gym.model.encoders import EncoderSpec, ImageEncoder, choose_encoder_weights
from rewarding_dino_gym.model.families import FAMILIES, UnknownEncoderError, WeightsFormatError, family_of
from rewarding_dino_gym.model.families.base import EncoderFamily, WeightsFormat
from rewarding_dino_gym.model.families.dinov2 import surrogate_rule as vit_rule


def test_every_model_name_has_one_family_and_its_patch_size():
    for name, family, patch in (("vit_small_patch16_dinov3.lvd1689m", "dinov3", 16),
                                ("vit_small_patch16_dinov3_qkvb", "dinov3", 16),
                                ("vit_small_patch14_dinov2.lvd142m", "dinov2", 14),
                                ("vit_large_patch14_reg4_dinov2", "dinov2", 14)):
        assert family_of(name).name == family and family_of(name).patch_size(name) == patch
        assert sum(f.owns(name) for f in FAMILIES.values()) == 1
    with pytest.raises(UnknownEncoderError, match="no encoder family owns the timm model 'vit_base_patch16_224'.*"
                                                  "DINOv3.*DINOv2"):
        family_of("vit_base_patch16_224")
    assert EncoderSpec().family == families.DEFAULT_FAMILY and EncoderSpec().name == families.default_family() \
        .default_model


def test_hub_ids_name_every_published_source():
    v2 = family_of("vit_small_patch14_dinov2.lvd142m")
    assert v2.hub_ids(v2.default_model) == {
        "timm": "timm/vit_small_patch14_dinov2.lvd142m", "transformers": "facebook/dinov2-small",
        "torch-hub": "https://dl.fbaipublicfiles.com/dinov2/dinov2_vits14/dinov2_vits14_pretrain.pth"}
    v3 = family_of("vit_small_patch16_dinov3.lvd1689m")
    assert v3.hub_ids(v3.default_model) == {"timm": "timm/vit_small_patch16_dinov3.lvd1689m",
                                            "transformers": "facebook/dinov3-vits16-pretrain-lvd1689m"}
    with pytest.raises(WeightsFormatError, match="DINOv3 vit_small_patch16_dinov3.lvd1689m has no torch.hub release"):
        ImageEncoder(weights="torch-hub", image_size=32, model_kwargs={"depth": 1})


def test_each_family_reads_its_own_weights_variable(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    monkeypatch.setenv("RDINO_DINOV2_WEIGHTS", "/models/dinov2_vits14_pretrain.pth")
    monkeypatch.delenv("RDINO_DINOV3_WEIGHTS", raising=False)
    assert choose_encoder_weights(name="vit_small_patch14_dinov2.lvd142m") == "/models/dinov2_vits14_pretrain.pth"
    assert choose_encoder_weights(name="vit_small_patch16_dinov3.lvd1689m") == "random"  # not DINOv2's variable
    assert choose_encoder_weights("hub", name="vit_small_patch14_dinov2.lvd142m") == "hub"


def test_a_family_registered_from_outside_works_with_no_other_change(monkeypatch):
    """timm's plain ViT-Ti/16 as a third family: one EncoderFamily, one registry entry."""
    plain = EncoderFamily(
        name="plainvit", title="plain ViT", default_model="vit_tiny_patch16_224.augreg_in21k",
        model_pattern=r"vit_tiny_patch16_224", surrogate_rule=vit_rule, surrogate_recipe=1,
        surrogate_stream="rdino-surrogate/plainvit/v1", weights_env_var="RDINO_PLAINVIT_WEIGHTS",
        transformers_model_type="vit", native_img_size=224,
        formats=(WeightsFormat("timm", "timm's own", lambda sd: "pos_embed" in sd),))
    monkeypatch.setitem(FAMILIES, plain.name, plain)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        enc = ImageEncoder("vit_tiny_patch16_224.augreg_in21k", weights="random", image_size=32)
        again = ImageEncoder("vit_tiny_patch16_224.augreg_in21k", weights="random", image_size=32)
    tokens, grid = enc.encode(np.zeros((1, 32, 32, 3), np.uint8))
    assert tokens.shape == (1, 4, 192) and grid == (2, 2)
    assert enc.spec.family == "plainvit" and enc.surrogate_recipe == 1 and enc.fingerprint == again.fingerprint
    assert EncoderSpec.from_dict(enc.describe()) == enc.spec


def test_every_preset_renders_at_a_size_its_encoders_patches_tile():
    from rewarding_dino_gym.training.presets import PRESETS

    for name, p in PRESETS.items():
        spec = EncoderSpec(name=p.encoder_name, image_size=p.image_size)  # refuses a size the patches do not tile
        assert p.image_size % family_of(spec.name).patch_size(spec.name) == 0, name
    assert {family_of(p.encoder_name).name for p in PRESETS.values()} == set(FAMILIES)  # a preset per family


def test_quickstart_with_another_familys_encoder_is_refused_up_front_naming_the_presets_that_fit(tmp_path):
    from rewarding_dino_gym.cli.quickstart import run_quickstart

    with pytest.raises(ValueError, match=r"image_size=64 is not a multiple of the patch size 14.*\[56, 70\].*"
                                         r"choose a preset for DINOv2 \(cpu-quick-dinov2, paper-dinov2\)"):
        run_quickstart(tmp_path / "q", "cpu-quick", encoder="vit_small_patch14_dinov2.lvd142m")
    assert not (tmp_path / "q").exists()  # nothing collected
