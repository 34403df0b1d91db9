"""The CUDA branches, exercised where a GPU exists (skipped with a reason elsewhere): the resident token cache on
the GPU, the memmap path's pinned host buffers and side-stream copies, bf16 autocast under the precision rule,
and shaping with the encoder on the GPU (equal to the CPU's within bf16's error)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tests.synthetic import write_fake_dataset, write_synthetic_cache

pytestmark = pytest.mark.skipif(not torch.cuda.is_available(),
                                reason="no CUDA device on this machine: the GPU branches run on a GPU machine")


@pytest.fixture(scope="module")
def cache(tmp_path_factory, tiny_encoder):
    root = tmp_path_factory.mktemp("cuda")
    ds = write_fake_dataset(root / "ds", episodes=6, steps=20)
    return write_synthetic_cache(ds, tiny_encoder, root / "features")


def test_gpu_batches_equal_the_cache_in_both_storages(cache):
    from rewarding_dino_gym.features.embed import FeatureCache
    from rewarding_dino_gym.training.batches import TokenBatcher
    from rewarding_dino_gym.training.pairs import PairBatch

    fc = FeatureCache(cache)
    cams = fc.cameras
    batch = PairBatch(better=fc.rows[[0, 5]], worse=fc.rows[[3, 1]], task=np.zeros(2, int), prompt=np.zeros(2, int),
                      second_view=np.array([0, 0]))
    outs = {}
    for storage in ("resident", "memmap"):
        b = TokenBatcher(fc, cams[0], cams[1:], torch.device("cuda"), torch.bfloat16, storage)
        out = b.gather(batch)
        assert out.device.type == "cuda" and out.dtype == torch.bfloat16
        if storage == "memmap":
            assert b._slots[0]["host"].is_pinned() and b._stream is not None  # pinned staging, side-stream copy
        else:
            assert b.resident.device.type == "cuda"
        outs[storage] = out.clone()
    assert torch.equal(outs["resident"], outs["memmap"])
    ref = torch.from_numpy(np.array(fc.tokens[cams[0]][0])).to(torch.bfloat16)
    assert torch.equal(outs["resident"][0, 0].cpu(), ref)


def test_training_on_cuda_learns_and_resident_equals_memmap(cache, tmp_path):
    from rewarding_dino_gym.model.precision import resolve_precision
    from rewarding_dino_gym.training.loop import TrainConfig, train

    assert resolve_precision("auto", torch.device("cuda")) == "bf16"
    runs = {}
    for storage in ("resident", "memmap"):
        cfg = TrainConfig(features=cache, out=tmp_path / storage, epochs=2, pairs_per_epoch=2048, batch_size=256,
                          val_pairs=1024, device="cuda", seed=0, lr=1e-3, lr_schedule="cosine", token_storage=storage)
        runs[storage] = train(cfg, progress=False)
    assert runs["resident"].history[0]["losses"] == runs["memmap"].history[0]["losses"]
    assert runs["resident"].best_val_accuracy > 0.6


def test_shaping_with_the_encoder_on_cuda_matches_cpu(tiny_encoder, text_encoder):
    from rewarding_dino_gym.model.reward_model import RewardModel
    from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper
    from tests.conftest import tiny_config
    from tests.fake_envs import PointMassEnv

    rewards = {}
    for device in ("cpu", "cuda"):
        model = RewardModel.from_config(tiny_config(), device=device, bf16=device == "cuda",
                                        text_encoder=text_encoder)
        env = PBRSRewardWrapper(PointMassEnv(max_steps=6), model, prompt="reach the green ball", base_reward="env")
        env.reset(seed=0)
        rewards[device] = [env.step(np.full(2, 0.5, np.float32))[1] for _ in range(5)]
    np.testing.assert_allclose(rewards["cuda"], rewards["cpu"], atol=0.05 * 10)  # bf16 on the GPU, scale 10
