"""RewardModel: inference contract, gradients, save/load, encoder binding checks (family, format, numerics,
fingerprint), and configs of earlier formats read as the encoders they were."""

from __future__ import annotations

import json
import shutil
import warnings

import numpy as np
import pytest
import torch
from safetensors.torch import save_file

from rewarding_dino_gym.hub.registry import PACKAGE_WEIGHTS, read_registry
from rewarding_dino_gym.model.encoders import EncoderSpec, ImageEncoder
from rewarding_dino_gym.model.families.dinov3 import SURROGATE_RECIPE
from rewarding_dino_gym.model.provenance import LEGACY_ENCODER_FIELDS
from rewarding_dino_gym.model.reward_model import EncoderMismatchError, RewardModel, RewardModelConfig
from rewarding_dino_gym.rendering.spec import RenderSpec
from tests.conftest import TINY
from tests.tolerances import assert_float32_close


def views(n=3, size=32, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.integers(0, 256, (n, size, size, 3), dtype=np.uint8) for _ in range(2)]


def test_score_contract(tiny_model):
    out = tiny_model.score(views(5), "open the drawer")
    assert out.shape == (5,) and out.dtype == np.float32
    assert not tiny_model.head.training
    assert_float32_close(tiny_model.score(views(5), "open the drawer", batch_size=2), out)  # batch 2 vs 5


def test_one_encoder_pass_for_all_views(tiny_model):
    before = tiny_model.image_encoder.calls
    tiny_model.score(views(4), "open the drawer")
    assert tiny_model.image_encoder.calls == before + 1


def test_encoder_frozen_head_trains(tiny_model):
    tokens = tiny_model.encode_views(views(4))
    assert not tokens.requires_grad
    tiny_model.head.train()
    s = tiny_model.score_tokens(tokens.clone(), tiny_model.goal_embedding("open the drawer"))
    s.sum().backward()
    assert all(p.grad is None for p in tiny_model.image_encoder.model.parameters())
    assert all(not p.requires_grad for p in tiny_model.image_encoder.model.parameters())
    assert all(p.grad is not None for p in tiny_model.head.parameters())
    assert float(sum(p.grad.abs().sum() for p in tiny_model.head.parameters())) > 0


def test_save_load_round_trip(tiny_model, tiny_encoder, text_encoder, tmp_path):
    with torch.no_grad():  # move FiLM off its identity init so prompts matter
        for p in tiny_model.head.film.parameters():
            p.add_(torch.randn_like(p) * 0.05)
    v = views(4, seed=1)
    ref = tiny_model.score(v, "open the drawer")
    assert not np.allclose(ref, tiny_model.score(v, "close the drawer"))
    tiny_model.save_pretrained(tmp_path / "m")
    cfg = json.loads((tmp_path / "m" / "config.json").read_text())
    assert cfg["encoder"] == tiny_encoder.describe()  # the whole spec under one key
    assert cfg["encoder"]["family"] == "dinov3" and cfg["encoder"]["surrogate"] is True
    assert not set(LEGACY_ENCODER_FIELDS) & set(cfg)
    assert cfg["render"]["cameras"] == ["gripperPOV", "corner"]
    loaded = RewardModel.from_pretrained(tmp_path / "m", image_encoder=tiny_encoder, text_encoder=text_encoder)
    np.testing.assert_array_equal(loaded.score(v, "open the drawer"), ref)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rebuilt = RewardModel.from_pretrained(tmp_path / "m", text_encoder=text_encoder)  # encoder from config
    np.testing.assert_array_equal(rebuilt.score(v, "open the drawer"), ref)
    tiny_model.save_pretrained(tmp_path / "half", dtype=torch.float16)
    half = RewardModel.from_pretrained(tmp_path / "half", image_encoder=tiny_encoder, text_encoder=text_encoder)
    np.testing.assert_allclose(half.score(v, "open the drawer"), ref, rtol=2e-2, atol=2e-2)


def test_refuses_other_encoder(tiny_model, text_encoder, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        other_seed = ImageEncoder(weights="random", image_size=32, seed=99, model_kwargs=TINY)
        other_size = ImageEncoder(weights="random", image_size=64, model_kwargs=TINY)
    with pytest.raises(EncoderMismatchError, match="SURROGATE.*another seed"):
        RewardModel.from_pretrained(tmp_path / "m", image_encoder=other_seed, text_encoder=text_encoder)
    with pytest.raises(EncoderMismatchError, match="image_size=32"):
        RewardModel.from_pretrained(tmp_path / "m", image_encoder=other_size, text_encoder=text_encoder)
    cfg = json.loads((tmp_path / "m" / "config.json").read_text())
    cfg["num_views"] = 3
    cfg["render"]["cameras"] = ["gripperPOV", "corner", "corner2"]
    (tmp_path / "m" / "config.json").write_text(json.dumps(cfg))
    with pytest.raises(EncoderMismatchError, match="2 views"):
        RewardModel.from_pretrained(tmp_path / "m", image_encoder=tiny_model.image_encoder, text_encoder=text_encoder)


def test_bad_inputs(tiny_model, tmp_path):
    v = views(2)
    with pytest.raises(TypeError, match="uint8"):
        tiny_model.score([x.astype(np.float32) for x in v], "open the drawer")
    with pytest.raises(ValueError, match=r"\(N, H, W, 3\)"):
        tiny_model.score([x[..., :1] for x in v], "open the drawer")
    with pytest.raises(ValueError, match="expects 32x32"):
        tiny_model.score([np.zeros((2, 48, 48, 3), np.uint8)] * 2, "open the drawer")
    with pytest.raises(ValueError, match="expected 2 views"):
        tiny_model.score(v[:1], "open the drawer")
    with pytest.raises(TypeError, match="sequence of per-camera"):
        tiny_model.score(v[0], "open the drawer")
    with pytest.raises(ValueError, match="non-empty"):
        tiny_model.score(v, "")
    with pytest.raises(FileNotFoundError, match="config.json"):
        RewardModel.from_pretrained(tmp_path)
    with pytest.raises(ValueError, match="one per view"):
        RewardModelConfig(num_views=3)
    with pytest.raises(ValueError, match="render at the size"):
        RewardModelConfig(EncoderSpec(image_size=32))


def test_config_records_surrogate_recipe(tiny_model, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    cfg = json.loads((tmp_path / "m" / "config.json").read_text())
    assert cfg["encoder"]["surrogate_recipe"] == SURROGATE_RECIPE


def test_old_recipe_head_refuses_naming_the_recipe_versions(tiny_model, text_encoder, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    path = tmp_path / "m" / "config.json"
    cfg = json.loads(path.read_text())
    del cfg["encoder"]["surrogate_recipe"]  # configs written before recipe versions existed: recipe 1 (torch-seeded)
    cfg["encoder"]["fingerprint"] = "1b632eba5e8d5a1b"
    path.write_text(json.dumps(cfg))
    with pytest.raises(EncoderMismatchError, match=r"recipe v1, this library builds recipe v2.*withdrawn"):
        RewardModel.from_pretrained(tmp_path / "m", text_encoder=text_encoder)


def test_same_recipe_other_fingerprint_says_surrogate_rebuilt_differently(tiny_model, text_encoder, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    path = tmp_path / "m" / "config.json"
    cfg = json.loads(path.read_text())
    cfg["encoder"]["fingerprint"] = "0123456789abcdef"
    path.write_text(json.dumps(cfg))
    with pytest.raises(EncoderMismatchError, match=r"SURROGATE.*recipe v2 \(the same.*rebuilt differently"):
        RewardModel.from_pretrained(tmp_path / "m", image_encoder=tiny_model.image_encoder, text_encoder=text_encoder)


def test_format_1_config_converts_to_typed_training_record_and_newer_refuses(tiny_model, text_encoder, tmp_path):
    import json

    from rewarding_dino_gym.model.reward_model import CONFIG_NAME, FORMAT_VERSION

    path = tiny_model.save_pretrained(tmp_path / "m")
    d = json.loads((path / CONFIG_NAME).read_text())
    assert d["format_version"] == FORMAT_VERSION == 3 and "training" in d
    old = {k: v for k, v in as_format_2(d).items() if k != "training"}  # as 0.1 wrote it: everything in metadata
    old.update(format_version=1, metadata={"tasks": ["drawer-open-v3"], "score_percentiles": [-1.0, 3.0],
                                           "recipe": {"tau": 2.0, "lr": 1e-3, "removed_key": 1},
                                           "second_view_choices": ["corner"], "dataset": "../data/train"})
    (path / CONFIG_NAME).write_text(json.dumps(old))
    cfg = RewardModel.load_config(path)
    assert cfg.training.tasks == ["drawer-open-v3"] and cfg.training.score_percentiles == [-1.0, 3.0]
    assert cfg.training.recipe.tau == 2.0 and cfg.training.second_view_choices == ["corner"]
    assert cfg.metadata == {"dataset": "../data/train"}  # only the free-form notes stay
    model = RewardModel.from_pretrained(path, text_encoder=text_encoder)
    from rewarding_dino_gym.shaping.pbrs import ModelPotential

    assert (ModelPotential(model, "open the drawer").offset, ModelPotential(model, "x").span) == (-1.0, 4.0)
    (path / CONFIG_NAME).write_text(json.dumps({**d, "format_version": 4}))
    with pytest.raises(ValueError, match="format version 4, newer than this library's 3: upgrade"):
        RewardModel.load_config(path)
    with pytest.raises(ValueError, match="score_percentiles"):
        RewardModelConfig.from_dict({**d, "training": {**d["training"], "score_percentiles": [2.0, 1.0]}})


def as_format_2(d: dict) -> dict:
    """A format-3 ``config.json`` dict as 0.2 (format 2) wrote it: the encoder flattened, one seed for both."""
    flat = {old: d["encoder"][new] for old, new in LEGACY_ENCODER_FIELDS.items()}
    return {**{k: v for k, v in d.items() if k != "encoder"}, **flat, "format_version": 2}


def test_a_shipped_heads_config_reads_as_its_dinov3_encoder_and_saves_whole(tmp_path, text_encoder):
    """A copy of the default head (config.json of format 2, checksummed in weights/registry.json, never edited)."""
    reg = read_registry(PACKAGE_WEIGHTS)
    src = PACKAGE_WEIGHTS / reg["models"][reg["default"]]["path"]
    for name in ("config.json", "head.safetensors", "calibration.json"):
        shutil.copy(src / name, tmp_path / name)
    raw = json.loads((tmp_path / "config.json").read_text())
    assert raw["format_version"] == 2 and "encoder_name" in raw and "encoder" not in raw
    cfg = RewardModel.load_config(tmp_path)
    assert cfg.encoder == EncoderSpec(
        name=raw["encoder_name"], weights=raw["encoder_weights"], image_size=raw["image_size"], seed=raw["seed"],
        model_kwargs=raw["encoder_kwargs"], fingerprint=raw["encoder_fingerprint"], surrogate=True,
        surrogate_recipe=raw["surrogate_recipe"], family="dinov3", format="surrogate", numerics="fp32")
    assert cfg.seed == raw["seed"] and cfg.image_size == raw["image_size"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = RewardModel.from_pretrained(tmp_path, text_encoder=text_encoder)  # the rebuilt surrogate fits
    size = cfg.image_size
    v = [np.random.default_rng(0).integers(0, 256, (2, size, size, 3), dtype=np.uint8)] * 2
    ref = model.score(v, "open the drawer")
    model.save_pretrained(tmp_path / "resaved")
    new = json.loads((tmp_path / "resaved" / "config.json").read_text())
    assert new["format_version"] == 3 and new["encoder"]["family"] == "dinov3" and "encoder_name" not in new
    again = RewardModel.from_pretrained(tmp_path / "resaved", image_encoder=model.image_encoder,
                                        text_encoder=text_encoder)
    assert again.config.encoder == model.config.encoder
    np.testing.assert_array_equal(again.score(v, "open the drawer"), ref)


def _dinov2_tiny(size: int = 28) -> ImageEncoder:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ImageEncoder("vit_small_patch14_dinov2.lvd142m", weights="random", image_size=size, model_kwargs=TINY)


def test_a_head_refuses_another_family_naming_both(tiny_model, text_encoder, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    with pytest.raises(EncoderMismatchError, match=(
            r"trained on DINOv3 vit_small_patch16_dinov3.lvd1689m \(surrogate format, .*fingerprint "
            r"c5730efff5ca4fe5\), but the given encoder is DINOv2 vit_small_patch14_dinov2.lvd142m \(surrogate "
            r"format.*encoder family it was trained on.*rdino embed --encoder vit_small_patch14_dinov2.lvd142m")):
        RewardModel.from_pretrained(tmp_path / "m", image_encoder=_dinov2_tiny(), text_encoder=text_encoder)


def test_same_weights_in_another_format_load_other_weights_are_refused_naming_both(tiny_model, tiny_encoder,
                                                                                   text_encoder, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    state = {k: v.contiguous() for k, v in tiny_encoder.model.state_dict().items()}
    save_file(state, str(tmp_path / "same.safetensors"))
    same = ImageEncoder(weights=str(tmp_path / "same.safetensors"), image_size=32, model_kwargs=TINY)
    assert (same.format, same.fingerprint) == ("timm", tiny_encoder.fingerprint)
    v = views(2, seed=3)
    loaded = RewardModel.from_pretrained(tmp_path / "m", image_encoder=same, text_encoder=text_encoder)
    np.testing.assert_array_equal(loaded.score(v, "open the drawer"), tiny_model.score(v, "open the drawer"))
    state["norm.weight"] = state["norm.weight"] * 1.01
    save_file(state, str(tmp_path / "other.safetensors"))
    other = ImageEncoder(weights=str(tmp_path / "other.safetensors"), image_size=32, model_kwargs=TINY)
    with pytest.raises(EncoderMismatchError, match=r"DINOv3 .*\(surrogate format, .*fingerprint c5730efff5ca4fe5\)"
                                                   r".*\(timm format, .*exact weights"):
        RewardModel.from_pretrained(tmp_path / "m", image_encoder=other, text_encoder=text_encoder)


def test_a_head_refuses_other_numerics(tiny_model, tiny_encoder, text_encoder, tmp_path):
    path = tiny_model.save_pretrained(tmp_path / "m") / "config.json"
    cfg = json.loads(path.read_text())
    cfg["encoder"]["numerics"] = "int8-v1"  # tokens of another arithmetic: same weights, other tokens
    path.write_text(json.dumps(cfg))
    with pytest.raises(EncoderMismatchError, match="computed in int8-v1, not fp32"):
        RewardModel.from_pretrained(tmp_path / "m", image_encoder=tiny_encoder, text_encoder=text_encoder)
    with pytest.raises(ValueError, match="numerics 'int8-v1' is not built by this library"):
        RewardModel.from_pretrained(tmp_path / "m", text_encoder=text_encoder)


def test_records_are_never_re_read_as_another_family():
    name = "vit_small_patch16_dinov3.lvd1689m"
    with pytest.raises(ValueError, match="family 'dinov2', but vit_small_patch16_dinov3.lvd1689m is a DINOv3 model"):
        EncoderSpec.from_dict({"name": name, "family": "dinov2"})
    with pytest.raises(ValueError, match="no encoder family owns the timm model 'vit_base_patch16_224'"):
        EncoderSpec.from_dict({"name": "vit_base_patch16_224"})  # a record before families: DINOv3 or an error
    assert EncoderSpec.from_dict({"name": name, "weights": "hub"}).format == "timm"
    assert EncoderSpec.from_dict({"name": name, "weights": "/models/x.pth"}).format is None  # not recorded


def test_flat_constructor_fields_warn_and_fold_into_the_encoder():
    render = RenderSpec(width=32, height=32)
    with pytest.warns(DeprecationWarning, match=r"RewardModelConfig\(image_size=, encoder_kwargs=\) is deprecated"
                                                r".*encoder=EncoderSpec"):
        old = RewardModelConfig(image_size=32, encoder_kwargs=TINY, seed=3, render=render)
    assert old.encoder == EncoderSpec(image_size=32, model_kwargs=TINY, seed=3) and old.seed == 3  # 0.2: one seed
    assert (old.image_size, old.encoder_kwargs, old.surrogate) == (32, TINY, None)
    new = RewardModelConfig(EncoderSpec(image_size=32, seed=5), seed=3, render=render)
    back = RewardModelConfig.from_dict(new.to_dict())
    assert (back.encoder.seed, back.seed) == (5, 3)  # the encoder's own seed travels apart from the head's
    with pytest.raises(TypeError, match="not both"):
        RewardModelConfig(EncoderSpec(image_size=32), image_size=32, render=render)
