"""Feature cache: tokens equal the encoder's, resume after a kill gives the same cache, mismatches refused; caches
of the format before encoder families read as the DINOv3 encoder they were made with."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.features.embed import CACHE_FORMAT_VERSION, CACHE_NAME, EmbedConfig, FeatureCache, embed
from rewarding_dino_gym.model.encoders import ImageEncoder
from tests.conftest import TINY
from tests.synthetic import write_fake_dataset


@pytest.fixture(scope="module")
def dataset(tmp_path_factory):
    return write_fake_dataset(tmp_path_factory.mktemp("ds"), episodes=3, steps=6)


def cfg(ds, out, **kw):
    return EmbedConfig(dataset=ds, out=out, encoder_weights="random", encoder_kwargs=TINY, precision="fp32",
                       batch_size=4, device="cpu", **kw)


def test_tokens_match_encoder(dataset, tmp_path, tiny_encoder):
    cache = embed(cfg(dataset, tmp_path / "f"), encoder=tiny_encoder, progress=False)
    ds = Dataset(dataset)
    assert cache.fingerprint == tiny_encoder.fingerprint and cache.meta["encoder"]["surrogate"] is True
    assert cache.tokens["corner"].dtype == np.float16 and cache.tokens["corner"].shape == (ds.num_frames, 4, 384)
    rows = np.array([0, 7, 30])
    expected = tiny_encoder.encode(ds.frame_images(rows, "corner"))[0].numpy()
    np.testing.assert_allclose(cache.tokens["corner"][cache.cache_rows(rows)].astype(np.float32), expected,
                               rtol=2e-3, atol=2e-3)


def test_kept_only_selects_dedup_rows(dataset, tmp_path, tiny_encoder):
    cache = embed(cfg(dataset, tmp_path / "k", kept_only=True, cameras=("corner",)), encoder=tiny_encoder,
                  progress=False)
    ds = Dataset(dataset)
    np.testing.assert_array_equal(cache.rows, np.flatnonzero(ds.index["kept"]))
    assert cache.cameras == ["corner"]
    dropped = np.flatnonzero(~ds.index["kept"])
    if len(dropped):
        with pytest.raises(ValueError, match="not in the cache"):
            cache.cache_rows(dropped[:1])


def test_killed_embed_resumes_to_same_cache(dataset, tmp_path, tiny_encoder, monkeypatch):
    clean = embed(cfg(dataset, tmp_path / "clean"), encoder=tiny_encoder, progress=False)
    real = Dataset.load_images
    calls = {"n": 0}

    def dies_in_third_shard(self, shard_id, camera):
        if shard_id == 2:
            calls["n"] += 1
            if calls["n"] == 2:  # first camera of shard 2 already written, then the process dies
                raise KeyboardInterrupt
        return real(self, shard_id, camera)

    monkeypatch.setattr(Dataset, "load_images", dies_in_third_shard)
    with pytest.raises(KeyboardInterrupt):
        embed(cfg(dataset, tmp_path / "resumed"), encoder=tiny_encoder, progress=False)
    with pytest.raises(ValueError, match="incomplete"):
        FeatureCache(tmp_path / "resumed")
    assert np.load(tmp_path / "resumed" / "done.npy").sum() == 2
    monkeypatch.setattr(Dataset, "load_images", real)
    resumed = embed(cfg(dataset, tmp_path / "resumed"), encoder=tiny_encoder, progress=False)
    for cam in clean.cameras:
        np.testing.assert_array_equal(np.asarray(clean.tokens[cam]), np.asarray(resumed.tokens[cam]))


def test_refuses_other_encoder_or_size(dataset, tmp_path, tiny_encoder):
    embed(cfg(dataset, tmp_path / "f", cameras=("corner",)), encoder=tiny_encoder, progress=False)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        other = ImageEncoder(weights="random", image_size=32, seed=5, model_kwargs=TINY)
        bigger = ImageEncoder(weights="random", image_size=64, model_kwargs=TINY)
    with pytest.raises(ValueError, match="another encoder"):
        embed(cfg(dataset, tmp_path / "f", cameras=("corner",)), encoder=other, progress=False)
    with pytest.raises(ValueError, match="32x32 but the encoder is set to 64"):
        embed(cfg(dataset, tmp_path / "g"), encoder=bigger, progress=False)
    with pytest.raises(ValueError, match="camera 'topview' is not in the dataset"):
        embed(cfg(dataset, tmp_path / "h", cameras=("topview",)), encoder=tiny_encoder, progress=False)



def test_refuses_before_work_when_the_disk_cannot_hold_the_cache(dataset, tmp_path, tiny_encoder, monkeypatch,
                                                                  capsys):
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**6, 10**6 - 1000, 1000))
    with pytest.raises(OSError, match=r"needs .* GB more but only .* free.*--kept-only.*fewer --cameras"):
        embed(cfg(dataset, tmp_path / "full"), encoder=tiny_encoder, progress=True)
    assert not list((tmp_path / "full").glob("tokens_*.npy"))  # refused before any token file was made
    ds = Dataset(dataset)
    need = ds.num_frames * 3 * 4 * 384 * 2
    monkeypatch.setattr(shutil, "disk_usage", lambda path: usage(10**12, 0, 10**12))
    embed(cfg(dataset, tmp_path / "full"), encoder=tiny_encoder, progress=True)
    assert f"= {need / 1e9:.2f} GB" in capsys.readouterr().out


# cache.json as 0.3.0-dev wrote it before encoder families (commit 98d11d9: no format_version, an encoder record
# without family/format/numerics), for write_fake_dataset(episodes=3, steps=6) and the tiny encoder, fp32
V1_CACHE_JSON = {
    "encoder": {"name": "vit_small_patch16_dinov3.lvd1689m", "weights": "random", "image_size": 32, "seed": 0,
                "model_kwargs": {"depth": 1}, "fingerprint": "c5730efff5ca4fe5", "surrogate": True,
                "surrogate_recipe": 2, "embed_dim": 384, "patch_size": 16},
    "dataset": "{dataset}", "dataset_frames": 36, "cameras": ["gripperPOV", "corner", "corner2"], "kept_only": False,
    "num_rows": 36, "tokens": 4, "grid": [2, 2], "dim": 384, "dtype": "float16",
    "render": {"cameras": ["gripperPOV", "corner", "corner2"], "width": 32, "height": 32, "fast": True,
               "rotate180": ["corner", "corner2", "corner3", "corner4"], "gripper_camera": "gripperPOV",
               "jitter_pos": 0.0, "jitter_rot_deg": 0.0},
    "bf16": False, "precision": "fp32"}


def test_an_old_format_cache_reads_as_its_dinov3_encoder_resumes_and_trains(dataset, tmp_path, tiny_encoder,
                                                                            text_encoder):
    from rewarding_dino_gym.model.reward_model import RewardModel
    from rewarding_dino_gym.training.loop import TrainConfig, train

    out = tmp_path / "old"
    embed(cfg(dataset, out), encoder=tiny_encoder, progress=False)  # the tokens: the same encoder, the same bytes
    old_json = json.dumps({**V1_CACHE_JSON, "dataset": str(Path(dataset).resolve())}, indent=1) + "\n"
    (out / CACHE_NAME).write_text(old_json)
    spec = FeatureCache(out).encoder_spec
    assert (spec.family, spec.numerics, spec.format, spec.fingerprint) == ("dinov3", "fp32", "surrogate",
                                                                           tiny_encoder.fingerprint)
    assert spec.tokens_key() == tiny_encoder.spec.tokens_key()
    embed(cfg(dataset, out), encoder=tiny_encoder, progress=False)  # resuming it: the same encoder
    assert (out / CACHE_NAME).read_text() == old_json  # the old record is kept as it was
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        other = ImageEncoder(weights="random", image_size=32, seed=5, model_kwargs=TINY)
    with pytest.raises(ValueError, match=r"another encoder \(DINOv3 .*fingerprint c5730efff5ca4fe5\), not DINOv3"):
        embed(cfg(dataset, out), encoder=other, progress=False)
    run = train(TrainConfig(features=out, out=tmp_path / "run", epochs=1, pairs_per_epoch=64, batch_size=32,
                            val_pairs=32, device="cpu", seed=1), progress=False)
    head = RewardModel.load_config(run.out / "last")
    assert head.encoder.tokens_key() == spec.tokens_key() and (head.encoder.seed, head.seed) == (0, 1)
    RewardModel.from_pretrained(run.out / "last", image_encoder=tiny_encoder, text_encoder=text_encoder)


DINOV2 = "vit_small_patch14_dinov2.lvd142m"


def test_a_dinov2_cache_records_its_encoder_and_a_dinov3_preset_is_refused(tmp_path, dataset):
    from rewarding_dino_gym.training.loop import TrainConfig, train

    ds = write_fake_dataset(tmp_path / "ds56", episodes=3, steps=6, size=56)
    config = EmbedConfig(dataset=ds, out=tmp_path / "f", encoder_name=DINOV2, encoder_weights="random",
                         encoder_kwargs=TINY, precision="fp32", batch_size=4, device="cpu")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cache = embed(config, progress=False)
    enc = cache.meta["encoder"]
    assert cache.meta["format_version"] == CACHE_FORMAT_VERSION and cache.meta["grid"] == [4, 4]
    assert (enc["family"], enc["image_size"], enc["patch_size"], enc["format"]) == ("dinov2", 56, 14, "surrogate")
    assert cache.tokens["corner"].shape == (cache.meta["num_rows"], 16, 384)
    with pytest.raises(ValueError, match=r"preset 'cpu-quick' is made for the encoder vit_small_patch16_dinov3"
                                         r".*holds tokens of DINOv2.*cpu-quick-dinov2"):
        train(TrainConfig(features=cache.root, out=tmp_path / "run", preset="cpu-quick", device="cpu"),
              progress=False)
    assert not (tmp_path / "run" / "last").exists()
    with pytest.raises(ValueError, match=r"image_size=32 is not a multiple of the patch size 14.*\[28, 42\]"):
        embed(EmbedConfig(dataset=dataset, out=tmp_path / "g", encoder_name=DINOV2, encoder_weights="random"),
              progress=False)
