"""RewardModel: inference contract, gradients, save/load, encoder binding checks."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch

from rewarding_dino_gym.model.encoders import ImageEncoder
from rewarding_dino_gym.model.reward_model import EncoderMismatchError, RewardModel, RewardModelConfig
from rewarding_dino_gym.model.surrogate import SURROGATE_RECIPE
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
    assert cfg["encoder_fingerprint"] == tiny_encoder.fingerprint and cfg["surrogate"] is True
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
        RewardModelConfig(image_size=32)


def test_config_records_surrogate_recipe(tiny_model, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    cfg = json.loads((tmp_path / "m" / "config.json").read_text())
    assert cfg["surrogate_recipe"] == SURROGATE_RECIPE


def test_old_recipe_head_refuses_naming_the_recipe_versions(tiny_model, text_encoder, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    path = tmp_path / "m" / "config.json"
    cfg = json.loads(path.read_text())
    del cfg["surrogate_recipe"]  # configs written before recipe versions existed: recipe 1 (torch-seeded)
    cfg["encoder_fingerprint"] = "1b632eba5e8d5a1b"
    path.write_text(json.dumps(cfg))
    with pytest.raises(EncoderMismatchError, match=r"recipe v1, this library builds recipe v2.*withdrawn"):
        RewardModel.from_pretrained(tmp_path / "m", text_encoder=text_encoder)


def test_same_recipe_other_fingerprint_says_surrogate_rebuilt_differently(tiny_model, text_encoder, tmp_path):
    tiny_model.save_pretrained(tmp_path / "m")
    path = tmp_path / "m" / "config.json"
    cfg = json.loads(path.read_text())
    cfg["encoder_fingerprint"] = "0123456789abcdef"
    path.write_text(json.dumps(cfg))
    with pytest.raises(EncoderMismatchError, match=r"SURROGATE.*recipe v2 \(the same.*rebuilt differently"):
        RewardModel.from_pretrained(tmp_path / "m", image_encoder=tiny_model.image_encoder, text_encoder=text_encoder)


def test_format_1_config_converts_to_typed_training_record_and_newer_refuses(tiny_model, text_encoder, tmp_path):
    import json

    from rewarding_dino_gym.model.reward_model import CONFIG_NAME, FORMAT_VERSION

    path = tiny_model.save_pretrained(tmp_path / "m")
    d = json.loads((path / CONFIG_NAME).read_text())
    assert d["format_version"] == FORMAT_VERSION == 2 and "training" in d
    old = {k: v for k, v in d.items() if k != "training"}  # as 0.1 wrote it: everything in metadata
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
    (path / CONFIG_NAME).write_text(json.dumps({**d, "format_version": 3}))
    with pytest.raises(ValueError, match="format version 3, newer than this library's 2: upgrade"):
        RewardModel.load_config(path)
    with pytest.raises(ValueError, match="score_percentiles"):
        RewardModelConfig.from_dict({**d, "training": {**d["training"], "score_percentiles": [2.0, 1.0]}})
