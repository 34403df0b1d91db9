"""Feature cache: tokens equal the encoder's, resume after a kill gives the same cache, mismatches refused."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.features.embed import EmbedConfig, FeatureCache, embed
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
