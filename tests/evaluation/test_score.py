"""Offline scoring: folders, npz and GIF inputs at another resolution; CSV + PNG; clear input errors."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from PIL import Image

from rewarding_dino_gym.evaluation.score import ScoreConfig, score_trajectory, to_model_size


def frames(n=5, h=48, w=64, seed=0):
    return np.random.default_rng(seed).integers(0, 256, (n, h, w, 3), dtype=np.uint8)


def write_folder(path, arr):
    path.mkdir()
    for i, f in enumerate(arr):
        Image.fromarray(f).save(path / f"{i:04d}.png")
    return path


def test_score_folders_writes_csv_and_png(tiny_model, tmp_path):
    a, b = write_folder(tmp_path / "grip", frames()), write_folder(tmp_path / "corner", frames(seed=1))
    out = tmp_path / "out" / "scores.csv"
    scores = score_trajectory(ScoreConfig(model=tmp_path, prompt="open the drawer", views=[a, b], out=out),
                              model=tiny_model)
    rows = list(csv.DictReader(open(out)))
    assert len(rows) == 5 and [int(r["frame"]) for r in rows] == list(range(5))
    np.testing.assert_allclose([float(r["score"]) for r in rows], scores, atol=1e-5)
    assert out.with_suffix(".png").stat().st_size > 5000
    direct = tiny_model.score([to_model_size(frames(), 32), to_model_size(frames(seed=1), 32)], "open the drawer")
    np.testing.assert_allclose(scores, direct, atol=1e-5)


def test_score_npz_and_gif(tiny_model, tmp_path):
    np.savez(tmp_path / "views.npz", gripperPOV=frames(4), corner=frames(4, seed=2))
    s = score_trajectory(ScoreConfig(model=tmp_path, prompt="open the drawer", views=[tmp_path / "views.npz"],
                                     out=tmp_path / "a.csv"), model=tiny_model)
    assert s.shape == (4,)
    gifs = []
    for k in range(2):
        imgs = [Image.fromarray(f) for f in frames(3, seed=k)]
        imgs[0].save(tmp_path / f"v{k}.gif", save_all=True, append_images=imgs[1:])
        gifs.append(tmp_path / f"v{k}.gif")
    s = score_trajectory(ScoreConfig(model=tmp_path, prompt="open the drawer", views=gifs, out=tmp_path / "b.csv"),
                         model=tiny_model)
    assert s.shape == (3,)


def test_score_input_errors(tiny_model, tmp_path):
    a = write_folder(tmp_path / "a", frames(5))
    b = write_folder(tmp_path / "b", frames(4))
    cfg = lambda views: ScoreConfig(model=tmp_path, prompt="open the drawer", views=views, out=tmp_path / "x.csv")
    with pytest.raises(ValueError, match=r"different frame counts \[5, 4\]"):
        score_trajectory(cfg([a, b]), model=tiny_model)
    with pytest.raises(ValueError, match="takes 2 views"):
        score_trajectory(cfg([a]), model=tiny_model)
    bad = tmp_path / "bad.mp4"
    bad.write_bytes(b"not a video")
    with pytest.raises(ValueError, match="cannot read video"):
        score_trajectory(cfg([bad, bad]), model=tiny_model)
    with pytest.raises(FileNotFoundError, match="does not exist"):
        score_trajectory(cfg([tmp_path / "nope", a]), model=tiny_model)
    with pytest.raises(ValueError, match="non-empty"):
        ScoreConfig(model=tmp_path, prompt=" ", views=[a, b], out=tmp_path / "x.csv")
