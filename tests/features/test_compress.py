"""PCA-compressed caches: exact PCA (= scikit-learn), an exact fold, and a trained head that deploys on full tokens."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from rewarding_dino_gym.features.compress import CompressConfig, PCAProjection, compress, fit_pca, fold_into_head
from rewarding_dino_gym.features.embed import FeatureCache
from rewarding_dino_gym.model.head import HeadConfig, RewardHead
from rewarding_dino_gym.model.reward_model import RewardModel
from rewarding_dino_gym.training.loop import TrainConfig, setup, train
from tests.synthetic import write_fake_dataset, write_synthetic_cache


@pytest.fixture(scope="module")
def full_cache(tmp_path_factory, tiny_encoder):
    root = tmp_path_factory.mktemp("pca")
    ds = write_fake_dataset(root / "ds", episodes=6, steps=20)
    return write_synthetic_cache(ds, tiny_encoder, root / "features")


def low_rank_tokens(rng, n=300, t=4, d=48, rank=6):
    basis = rng.normal(size=(rank, d)) * np.linspace(3, 1, rank)[:, None]
    return (rng.normal(size=(n, t, rank)) @ basis + rng.normal(0, 0.05, (n, t, d)) + 2.0).astype(np.float32)


def test_pca_equals_scikit_learn():
    from sklearn.decomposition import PCA

    rng = np.random.default_rng(0)
    tokens = {"gripperPOV": low_rank_tokens(rng), "corner": low_rank_tokens(rng)}
    pca = fit_pca(tokens, [["gripperPOV"], ["corner"]], k=6, sample_rows=300, seed=0, chunk_rows=64)
    for v, cam in enumerate(("gripperPOV", "corner")):
        ref = PCA(n_components=6, svd_solver="full").fit(tokens[cam].reshape(-1, 48).astype(np.float64))
        np.testing.assert_allclose(pca.mean[v], ref.mean_, atol=1e-9)
        np.testing.assert_allclose(np.abs((pca.components[v] * ref.components_).sum(1)), 1.0, atol=1e-6)
        assert pca.explained[v] == pytest.approx(ref.explained_variance_ratio_.sum(), abs=1e-6)
        assert pca.explained[v] > 0.99  # rank 6 plus small noise


def test_fold_reproduces_the_compressed_head_on_full_tokens(tmp_path):
    rng = np.random.default_rng(1)
    tokens = {"gripperPOV": low_rank_tokens(rng), "corner": low_rank_tokens(rng)}
    pca = fit_pca(tokens, [["gripperPOV"], ["corner"]], k=8, sample_rows=200, seed=0)
    pca.save(tmp_path / "pca.safetensors")
    pca = PCAProjection.load(tmp_path / "pca.safetensors")  # the fold works from the saved file
    torch.manual_seed(0)
    head = RewardHead(HeadConfig(num_views=2, num_tokens=4, token_dim=8, goal_dim=6)).eval()
    with torch.no_grad():
        for p in head.parameters():
            p.add_(torch.randn_like(p) * 0.1)
    full = fold_into_head(head, pca).eval()
    assert full.config.token_dim == 48 and full.proj[0].weight.shape == (4, 48, 1)
    x = torch.from_numpy(rng.normal(2.0, 1.0, (16, 2, 4, 48)).astype(np.float32))  # random, not low rank
    z = np.stack([pca.project(x[:, 0].numpy(), "gripperPOV"), pca.project(x[:, 1].numpy(), "corner")], 1)
    goal = torch.randn(6)
    with torch.no_grad():
        want = head(torch.from_numpy(z.astype(np.float32)), goal)
        got = full(x, goal)
    assert want.std() > 1e-3
    torch.testing.assert_close(got, want, atol=1e-4, rtol=0)
    with pytest.raises(ValueError, match="k=8"):
        fold_into_head(RewardHead(HeadConfig(num_views=2, num_tokens=4, token_dim=5, goal_dim=6)), pca)


def test_train_on_compressed_cache_saves_a_full_token_head(full_cache, tmp_path, text_encoder):
    small = compress(CompressConfig(features=full_cache, k=8, out=tmp_path / "pca8", sample_rows=64), progress=False)
    big = FeatureCache(full_cache)
    c = small.meta["compression"]
    assert small.meta["dim"] == 8 and c["slots"] == [["gripperPOV"], ["corner", "corner2"]]
    assert small.tokens["corner"].shape == (*big.tokens["corner"].shape[:2], 8)
    size = {cam: (small.root / f"tokens_{cam}.npy").stat().st_size for cam in small.cameras}
    assert all(s < (full_cache / f"tokens_{cam}.npy").stat().st_size / 8 * 1.2 for cam, s in size.items())
    with pytest.raises(ValueError, match="already compressed"):
        compress(CompressConfig(features=small.root, k=4, out=tmp_path / "again"), progress=False)

    cfg = TrainConfig(features=small.root, out=tmp_path / "run", epochs=4, pairs_per_epoch=2048, batch_size=256,
                      val_pairs=1024, device="cpu", seed=0, lr=1e-3, lr_schedule="cosine")
    result = train(cfg, progress=False)
    assert result.best_val_accuracy > 0.9  # the 2-d reward code survives k=8
    model = RewardModel.from_pretrained(tmp_path / "run" / "last", text_encoder=text_encoder)
    assert model.head.config.token_dim == big.meta["dim"] and model.config.metadata["compression"]["k"] == 8
    # the saved head on full tokens scores as the trained k-dim head does on their (float32) projections
    s = setup(TrainConfig(**{**cfg.__dict__, "resume": True}))  # rebuilds the k-dim head and loads its state
    from safetensors.torch import load_file

    s.model.head.load_state_dict(torch.load(tmp_path / "run" / "trainer_state.pt", weights_only=True)["train_head"])
    rows = np.arange(0, len(big.rows), 7)
    x = np.stack([np.asarray(big.tokens["gripperPOV"][rows], np.float32),
                  np.asarray(big.tokens["corner"][rows], np.float32)], 1)
    pca = s.trained.projection
    z = np.stack([pca.project(x[:, 0], "gripperPOV"), pca.project(x[:, 1], "corner")], 1)
    goal = s.goals[0]
    with torch.no_grad():
        want = s.model.head.eval()(torch.from_numpy(z.astype(np.float32)), goal)
        got = model.head(torch.from_numpy(x), goal)
    torch.testing.assert_close(got, want, atol=1e-4, rtol=0)
    assert set(load_file(str(tmp_path / "run" / "last" / "head.safetensors"))) == set(model.head.state_dict())
