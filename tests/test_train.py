"""Training: learns a known ranking, resumes exactly, writes checkpoints/logs, refuses bad configs."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from rewarding_dino_gym import train as train_mod
from rewarding_dino_gym.model import RewardModel
from rewarding_dino_gym.train import TrainConfig, preset, split_trajectories, train

from .synthetic import write_fake_dataset, write_synthetic_cache


@pytest.fixture(scope="module")
def cache(tmp_path_factory, tiny_encoder):
    root = tmp_path_factory.mktemp("run")
    ds = write_fake_dataset(root / "ds", episodes=6, steps=20)
    return write_synthetic_cache(ds, tiny_encoder, root / "features")


def cfg(cache, out, **kw):
    base = dict(features=cache, out=out, epochs=3, pairs_per_epoch=2048, batch_size=256, val_pairs=1024,
                device="cpu", seed=0, lr=1e-3, lr_schedule="cosine")
    return TrainConfig(**{**base, **kw})


def test_learns_known_ranking_quickly(cache, tmp_path, text_encoder):
    result = train(cfg(cache, tmp_path / "run", epochs=6), progress=False)
    assert result.best_val_accuracy > 0.95
    losses = [h["train_loss"] for h in result.history]
    assert losses[-1] < losses[0]
    for d in ("best", "last"):
        for f in ("config.json", "head.safetensors"):
            assert (tmp_path / "run" / d / f).is_file()
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3, 4, 5, 6]
    assert list((tmp_path / "run" / "tb").glob("events.out.tfevents.*"))
    model = RewardModel.from_pretrained(tmp_path / "run" / "best", text_encoder=text_encoder)
    meta = model.config.metadata
    assert meta["surrogate_encoder"] is True and meta["tasks"] == ["drawer-open-v3", "door-open-v3"]
    assert meta["second_view_choices"] == ["corner", "corner2"] and meta["val_accuracy"] > 0.95
    assert model.config.render.cameras == ("gripperPOV", "corner")


def test_resume_reproduces_uninterrupted_losses(cache, tmp_path, monkeypatch):
    straight = train(cfg(cache, tmp_path / "a"), progress=False)
    real = train_mod.train_epoch

    def killed_in_epoch_2(s, config, optimizer, epoch):
        if epoch == 2:
            real(s, config, optimizer, epoch)  # the epoch's work is lost: no checkpoint was written
            raise KeyboardInterrupt
        return real(s, config, optimizer, epoch)

    monkeypatch.setattr(train_mod, "train_epoch", killed_in_epoch_2)
    with pytest.raises(KeyboardInterrupt):
        train(cfg(cache, tmp_path / "b"), progress=False)
    monkeypatch.setattr(train_mod, "train_epoch", real)
    resumed = train(cfg(cache, tmp_path / "b"), progress=False)
    assert len(resumed.history) == 3
    for h1, h2 in zip(straight.history, resumed.history):
        assert h1["losses"] == h2["losses"]
        assert h1["val_accuracy"] == h2["val_accuracy"]
    from safetensors.numpy import load_file

    a, b = (load_file(str(tmp_path / d / "last" / "head.safetensors")) for d in ("a", "b"))
    assert a.keys() == b.keys() and all(np.array_equal(a[k], b[k]) for k in a)


def test_in_ram_equals_memmap(cache, tmp_path):
    a = train(cfg(cache, tmp_path / "m", epochs=1), progress=False)
    b = train(cfg(cache, tmp_path / "r", epochs=1, in_ram=True), progress=False)
    assert a.history[0]["losses"] == b.history[0]["losses"]


def test_other_supervision_sources_train(cache, tmp_path):
    for kind in ("sparse", "demo"):
        r = train(cfg(cache, tmp_path / kind, epochs=1, pairs_per_epoch=512), progress=False)
        assert np.isfinite(r.history[0]["train_loss"])


def test_bad_configs_fail_before_training(cache, tmp_path):
    with pytest.raises(ValueError, match="camera 'topview' is not in the feature cache"):
        train(cfg(cache, tmp_path / "x", second_views=("topview",)), progress=False)
    with pytest.raises(ValueError, match=r"task\(s\) \['window-open-v3'\] are not in the dataset"):
        train(cfg(cache, tmp_path / "x", tasks=("window-open-v3",)), progress=False)
    with pytest.raises(ValueError, match="needs preference_file"):
        cfg(cache, tmp_path / "x", supervision="preferences")
    meta = json.loads((cache / "cache.json").read_text())
    bad = tmp_path / "badcache"
    bad.mkdir()
    for f in cache.iterdir():
        (bad / f.name).symlink_to(f)
    (bad / "cache.json").unlink()
    meta["encoder"]["fingerprint"] = "0123456789abcdef"
    (bad / "cache.json").write_text(json.dumps(meta))
    with pytest.raises(ValueError, match="fingerprint"):
        train(cfg(bad, tmp_path / "y"), progress=False)
    assert not (tmp_path / "y" / "last").exists()


def test_val_split_by_trajectory_and_presets():
    traj = np.repeat(np.arange(10), 5)
    task = np.zeros(50, int)
    policy = np.repeat([0, 1] * 5, 5)
    val = split_trajectories(traj, task, policy, 0.2, seed=0)
    assert len(np.unique(traj[val])) == 2 and set(policy[val]) == {0, 1}
    for t in np.unique(traj):
        assert len(set(val[traj == t])) == 1  # a trajectory is never split
    assert preset("paper").image_size == 512 and len(preset("paper").tasks) == 24
    with pytest.raises(ValueError, match="unknown preset"):
        preset("huge")
