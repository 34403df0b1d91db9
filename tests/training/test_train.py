"""Training: learns a known ranking, resumes exactly, writes checkpoints/logs, refuses bad configs."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from rewarding_dino_gym.model.reward_model import RewardModel
from rewarding_dino_gym.training import loop as train_mod
from rewarding_dino_gym.training.loop import TrainConfig, preset, train
from rewarding_dino_gym.training.pairs import split_trajectories
from tests.synthetic import write_fake_dataset, write_synthetic_cache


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
    tail = json.loads((tmp_path / "run" / "best" / "config.json").read_text())["metadata"]["history_tail"]
    assert "losses" not in tail and tail["epoch"] >= 1  # per-batch losses stay out of the shipped config
    rows = list(csv.DictReader(open(tmp_path / "run" / "metrics.csv")))
    assert [int(r["epoch"]) for r in rows] == [1, 2, 3, 4, 5, 6]
    assert list((tmp_path / "run" / "tb").glob("events.out.tfevents.*"))
    model = RewardModel.from_pretrained(tmp_path / "run" / "best", text_encoder=text_encoder)
    meta, rec = model.config.metadata, model.config.training
    assert meta["surrogate_encoder"] is True and rec.tasks == ["drawer-open-v3", "door-open-v3"]
    assert rec.second_view_choices == ["corner", "corner2"] and rec.val_accuracy > 0.95
    assert rec.recipe.lr == 1e-3 and rec.recipe.tau == 2.0 and len(rec.score_percentiles) == 2
    assert not {"tasks", "prompts", "score_percentiles", "recipe"} & set(meta)  # typed fields, not free-form keys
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


@pytest.mark.parametrize("precision", ["fp32", "bf16"])
def test_resident_equals_memmap(cache, tmp_path, precision):
    # bf16 autocast runs in software where the CPU lacks AVX512-BF16/AMX (147 s for the fp32 run's 8 batches of 256
    # pairs on an AVX2-only CPU): 2 batches of 128 check the same thing, that both storages feed identical 16-bit
    # tokens to training (the bf16 gather itself: test_batches_are_16_bit_views_in_pair_order)
    small = {"pairs_per_epoch": 256, "batch_size": 128, "val_pairs": 256}
    kw = dict(epochs=1, precision=precision, **(small if precision == "bf16" else {}))
    a = train(cfg(cache, tmp_path / "m", token_storage="memmap", **kw), progress=False)
    b = train(cfg(cache, tmp_path / "r", token_storage="resident", **kw), progress=False)
    assert a.history[0]["losses"] == b.history[0]["losses"]
    assert np.isfinite(a.history[0]["losses"]).all()


def test_batches_are_16_bit_views_in_pair_order(cache):
    import torch

    from rewarding_dino_gym.features.embed import FeatureCache
    from rewarding_dino_gym.training.batches import TokenBatcher
    from rewarding_dino_gym.training.pairs import PairBatch

    fc = FeatureCache(cache)
    cams = fc.cameras
    batch = PairBatch(better=fc.rows[[0, 5]], worse=fc.rows[[3, 1]], task=np.zeros(2, int), prompt=np.zeros(2, int),
                      second_view=np.array([0, len(cams) - 2]))
    expect_rows = [0, 5, 3, 1]
    for storage in ("resident", "memmap"):
        for dtype, tok in ((torch.float32, torch.float16), (torch.bfloat16, torch.bfloat16)):
            b = TokenBatcher(fc, cams[0], cams[1:], torch.device("cpu"), dtype, storage)
            assert b.storage == storage
            out = b.gather(batch)
            assert out.shape == (4, 2, *fc.tokens[cams[0]].shape[1:]) and out.dtype == tok
            for i, r in enumerate(expect_rows):
                second = cams[1:][batch.second_view[i % 2]]
                ref0 = torch.from_numpy(np.array(fc.tokens[cams[0]][r])).to(tok)
                ref1 = torch.from_numpy(np.array(fc.tokens[second][r])).to(tok)
                assert torch.equal(out[i, 0], ref0) and torch.equal(out[i, 1], ref1)
    assert TokenBatcher(fc, cams[0], cams[1:], torch.device("cpu"), storage="auto", budget_bytes=0).storage == "memmap"


def test_other_supervision_sources_train(cache, tmp_path):
    for kind in ("sparse", "demo"):
        r = train(cfg(cache, tmp_path / kind, epochs=1, pairs_per_epoch=512), progress=False)
        assert np.isfinite(r.history[0]["train_loss"])


def test_bad_configs_fail_before_training(cache, tmp_path):
    with pytest.raises(ValueError, match="camera 'topview' is not in the feature cache"):
        train(cfg(cache, tmp_path / "x", second_views=("topview",)), progress=False)
    with pytest.raises(ValueError, match=r"task\(s\) \['window-open-v3'\] are not in the dataset"):
        train(cfg(cache, tmp_path / "x", tasks=("window-open-v3",)), progress=False)
    with pytest.raises(ValueError, match=r"policy_share=0.3 needs supervision='analytic'"):
        cfg(cache, tmp_path / "x", supervision="sparse", policy_share=0.3)
    with pytest.raises(ValueError, match=r"policy_share must be in \(0, 1\), got 1.5"):
        cfg(cache, tmp_path / "x", policy_share=1.5)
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
    paper = preset("paper")  # the paper's 25 training tasks: 24 Meta-World tasks and pick-cube
    assert paper.image_size == 512 and len(paper.tasks) == 25 and "pick-cube" in paper.tasks
    # the written-out 24 (so the shipped head's preset never changes with the catalogue) are the catalogue's
    assert preset("cpu-24task").tasks == tuple(t for t in paper.tasks if t != "pick-cube")
    assert len(preset("cpu-24task").tasks) == 24 and "pick-cube" not in preset("cpu-24task").tasks
    with pytest.raises(ValueError, match="unknown preset"):
        preset("huge")


def test_held_out_task_is_never_trained_on_unless_named(tmp_path, tiny_encoder):
    ds = write_fake_dataset(tmp_path / "ds", tasks=("drawer-open-v3", "drawer-close-v3"), episodes=4, steps=10)
    feats = write_synthetic_cache(ds, tiny_encoder, tmp_path / "features")
    default = train(cfg(feats, tmp_path / "a", epochs=1, pairs_per_epoch=256), progress=False)
    meta = RewardModel.load_config(default.out / "last").training
    assert meta.tasks == ["drawer-open-v3"]
    named = train(cfg(feats, tmp_path / "b", epochs=1, pairs_per_epoch=256,
                      tasks=("drawer-open-v3", "drawer-close-v3")), progress=False)
    assert RewardModel.load_config(named.out / "last").training.tasks == ["drawer-open-v3", "drawer-close-v3"]
    only_held = write_fake_dataset(tmp_path / "ho", tasks=("drawer-close-v3",), episodes=2, steps=5)
    with pytest.raises(ValueError, match="only held-out tasks.*name them in --tasks"):
        train(cfg(write_synthetic_cache(only_held, tiny_encoder, tmp_path / "hof"), tmp_path / "c"), progress=False)


def test_cli_preset_applies_its_tasks():
    import argparse

    from rewarding_dino_gym.cli import train as train_cli

    p = argparse.ArgumentParser()
    train_cli.add_arguments(p)
    with_preset = train_cli.config_from_args(p.parse_args(["f", "--out", "o", "--preset", "cpu-small"]))
    assert with_preset.tasks == preset("cpu-small").tasks and with_preset.preset == "cpu-small"
    assert train_cli.config_from_args(p.parse_args(["f", "--out", "o"])).tasks is None
    paper = train_cli.config_from_args(p.parse_args(["f", "--out", "o", "--preset", "paper"]))
    assert "drawer-close-v3" not in paper.tasks and len(paper.tasks) == 25 and "pick-cube" in paper.tasks


def test_resume_with_another_recipe_is_refused(cache, tmp_path):
    train(cfg(cache, tmp_path / "r", epochs=1, pairs_per_epoch=256), progress=False)
    for change, name in (({"lr": 3e-4}, "lr"), ({"epochs": 2}, "epochs"), ({"supervision": "sparse"}, "supervision"),
                         ({"tasks": ("drawer-open-v3",)}, "tasks"), ({"lr_schedule": "constant"}, "lr_schedule")):
        with pytest.raises(ValueError, match=rf"another recipe \({name}: .*--no-resume"):
            train(cfg(cache, tmp_path / "r", pairs_per_epoch=256, **{"epochs": 1, **change}), progress=False)
    again = train(cfg(cache, tmp_path / "r", epochs=1, pairs_per_epoch=256), progress=False)  # same recipe: resumes
    assert len(again.history) == 1
    fresh = train(cfg(cache, tmp_path / "r", epochs=1, pairs_per_epoch=256, lr=3e-4, resume=False), progress=False)
    assert len(fresh.history) == 1


def test_policy_share_is_recorded_in_the_recipe(cache, tmp_path):
    train(cfg(cache, tmp_path / "share", epochs=1, pairs_per_epoch=512, policy_share=0.3), progress=False)
    recipe = json.loads((tmp_path / "share" / "best" / "config.json").read_text())["training"]["recipe"]
    assert recipe["policy_share"] == 0.3
    assert RewardModel.from_pretrained(tmp_path / "share" / "best").config.training.recipe.policy_share == 0.3
    train(cfg(cache, tmp_path / "plain", epochs=1, pairs_per_epoch=512), progress=False)
    plain = json.loads((tmp_path / "plain" / "best" / "config.json").read_text())["training"]["recipe"]
    assert "policy_share" not in plain  # uniform runs write the records they always did
