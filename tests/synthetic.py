"""Synthetic datasets and feature caches with known rewards, for embed/pairs/train/evaluate tests."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np
import torch

from rewarding_dino_gym.collect.dataset import build_index, write_shard
from rewarding_dino_gym.rendering.spec import RenderSpec

CAMS = ("gripperPOV", "corner", "corner2")
TASKS = ("drawer-open-v3", "door-open-v3")


def write_fake_dataset(root: Path, tasks=TASKS, episodes: int = 6, steps: int = 20, size: int = 32,
                       cameras=CAMS, seed: int = 0, constant_reward_task: str | None = None,
                       saved_policy_episodes: int = 0) -> Path:
    """Episodes alternate random/expert; reward rises along expert episodes, wanders in random ones. Then
    ``saved_policy_episodes`` of policy kind 2 (a saved policy that gets halfway: reward rises to 5)."""
    rng = np.random.default_rng(seed)
    meta = {"format_version": 1, "tasks": list(tasks), "seed": seed, "eps_c": 0.01, "eps_r": 0.01,
            "render": RenderSpec(cameras=cameras, width=size, height=size).to_dict()}
    root.mkdir(parents=True, exist_ok=True)
    (root / "dataset.json").write_text(json.dumps(meta))
    for task in tasks:
        for ep in range(episodes + saved_policy_episodes):
            kind = 2 if ep >= episodes else ep % 2
            expert = kind == 1
            t = np.arange(steps)
            reward = (10 * t / steps if expert else 5 * t / steps + rng.normal(0, 0.2, steps) if kind == 2
                      else np.abs(np.cumsum(rng.normal(0, 0.3, steps))))
            if task == constant_reward_task:
                reward = np.full(steps, 1.0)
            arrays = {"reward": reward.astype(np.float32), "success": (reward > 8.5),
                      "tcp": rng.uniform(0, 0.3, (steps, 3)).astype(np.float32),
                      "action": rng.uniform(-1, 1, (steps, 4)).astype(np.float32),
                      "state": rng.normal(size=(steps, 5)).astype(np.float32),
                      "episode": np.full(steps, ep, np.int32), "step": t.astype(np.int32),
                      "policy": np.full(steps, kind, np.int8), "acting": np.full(steps, int(kind > 0), np.int8),
                      "ep_cam_jitter": np.zeros((1, 6), np.float32)}
            for cam in cameras:
                arrays[f"img_{cam}"] = rng.integers(0, 256, (steps, size, size, 3), dtype=np.uint8)
            write_shard(root, task, ep, arrays)
    build_index(root)
    return root


def write_synthetic_cache(dataset: Path, encoder, out: Path, noise: float = 0.05, scale: float = 10.0,
                          seed: int = 0) -> Path:
    """A feature cache whose tokens encode the normalised reward r as a rotation in a 2-d plane.

    tokens = noise + scale * (cos(pi r / 2) u + sin(pi r / 2) v): the reward sits in the token *direction*, as
    object positions do in real patch features. (A rank-1 code r * u would not do: the LayerNorm after the
    head's first layer divides such a magnitude out.)
    """
    from rewarding_dino_gym.collect.dataset import Dataset

    ds = Dataset(dataset)
    rng = np.random.default_rng(seed)
    n, t, d = ds.num_frames, 4, encoder.embed_dim
    u, v = np.linalg.qr(rng.normal(size=(d, 2)))[0].T
    out.mkdir(parents=True, exist_ok=True)
    r = ds.index["reward_norm"]
    for cam in ds.cameras:
        theta = (np.pi / 2 * r)[:, None, None]
        tok = rng.normal(0, noise, (n, t, d)) + scale * (np.cos(theta) * u + np.sin(theta) * v)
        np.save(out / f"tokens_{cam}.npy", tok.astype(np.float16))
    np.save(out / "rows.npy", np.arange(n))
    np.save(out / "done.npy", np.ones(len(ds.shards), bool))
    meta = {"encoder": encoder.describe(), "dataset": str(Path(dataset).resolve()), "dataset_frames": n,
            "cameras": list(ds.cameras), "kept_only": False, "num_rows": n, "tokens": t, "grid": [2, 2], "dim": d,
            "dtype": "float16", "render": ds.render.to_dict(), "bf16": False}
    (out / "cache.json").write_text(json.dumps(meta))
    return out


def random_images(n: int, size: int, seed: int = 0) -> np.ndarray:
    """``n`` uint8 RGB images ``(n, size, size, 3)`` of uniform noise."""
    return np.random.default_rng(seed).integers(0, 256, (n, size, size, 3), dtype=np.uint8)


def surrogate_encoder(size: int, model_kwargs: dict, layer_scale: float | None = None):
    """A tiny random-init surrogate encoder (its warning silenced); ``layer_scale``: every block's layer-scales set
    to it (1.0 makes the blocks carry real weight: the *stress* model, where int8 errors show)."""
    from rewarding_dino_gym.model.encoders import ImageEncoder

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the random-init surrogate warns
        enc = ImageEncoder(weights="random", image_size=size, model_kwargs=model_kwargs)
    if layer_scale is not None:  # before the fingerprint is first read: it keys the ONNX cache
        with torch.no_grad():
            for blk in enc.model.blocks:
                blk.gamma_1.fill_(layer_scale)
                blk.gamma_2.fill_(layer_scale)
    return enc
