"""Dataset format: dedup with a known answer, normalisation, summary and coverage plots."""

from __future__ import annotations

import json

import numpy as np

from rewarding_dino_gym.collect.dataset import (
    Dataset,
    build_index,
    coverage_plots,
    dedup_mask,
    summary_text,
    write_shard,
)
from rewarding_dino_gym.rendering.spec import RenderSpec


def test_dedup_known_answer():
    # 3 bins: two points within 1 cm and 1% reward of each other, one far in space, one far in reward
    tcp = np.array([[0.101, 0.2, 0.3], [0.105, 0.203, 0.301], [0.5, 0.2, 0.3], [0.102, 0.2, 0.3]])
    rn = np.array([0.501, 0.505, 0.5, 0.9])
    keep = dedup_mask(tcp, rn)
    assert keep.sum() == 3 and keep[2] and keep[3] and keep[0] != keep[1]
    many = np.repeat(tcp[:1], 100, axis=0)
    assert dedup_mask(many, np.full(100, 0.3)).sum() == 1
    grid = np.stack(np.meshgrid(np.arange(5), np.arange(4), [0], indexing="ij"), -1).reshape(-1, 3) * 0.05 + 0.001
    assert dedup_mask(grid, np.zeros(len(grid))).sum() == 20  # every point in its own bin


def _fake_dataset(root, n=40):
    meta = {"format_version": 1, "tasks": ["a-v3", "b-v3"], "seed": 0, "eps_c": 0.01, "eps_r": 0.01,
            "render": RenderSpec(cameras=("gripperPOV",), width=16, height=16).to_dict()}
    root.mkdir(parents=True, exist_ok=True)
    (root / "dataset.json").write_text(json.dumps(meta))
    rng = np.random.default_rng(0)
    for t, scale in (("a-v3", 10.0), ("b-v3", 2.0)):
        write_shard(root, t, 0, {
            "reward": (np.linspace(1, scale, n)).astype(np.float32), "success": np.zeros(n, bool),
            "tcp": rng.uniform(0, 0.05, (n, 3)).astype(np.float32),
            "episode": np.repeat([0, 1], n // 2).astype(np.int32),
            "step": np.tile(np.arange(n // 2), 2).astype(np.int32), "policy": np.repeat([0, 1], n // 2).astype(np.int8),
            "acting": np.zeros(n, np.int8), "img_gripperPOV": rng.integers(0, 255, (n, 16, 16, 3), dtype=np.uint8)})


def test_normalisation_per_task_and_index(tmp_path):
    _fake_dataset(tmp_path)
    stats = build_index(tmp_path)
    ds = Dataset(tmp_path)
    for task in ds.tasks:
        rn = ds.index["reward_norm"][ds.task_rows(task)]
        assert rn.min() == 0.0 and rn.max() == 1.0
    assert stats["tasks"]["a-v3"]["reward_max"] == 10.0 and stats["tasks"]["b-v3"]["reward_max"] == 2.0
    assert len(np.unique(ds.index["traj"])) == 4
    rows = np.array([45, 3, 41])
    imgs = ds.frame_images(rows, "gripperPOV")
    np.testing.assert_array_equal(imgs[1], ds.load_images(0, "gripperPOV")[3])
    np.testing.assert_array_equal(imgs[0], ds.load_images(1, "gripperPOV")[5])
    assert "a-v3" in summary_text(tmp_path)


def test_coverage_plots(tmp_path):
    _fake_dataset(tmp_path / "ds")
    build_index(tmp_path / "ds")
    paths = coverage_plots(tmp_path / "ds", tmp_path / "plots")
    assert len(paths) == 2 and all(p.stat().st_size > 10_000 for p in paths)
