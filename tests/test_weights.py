"""Shipped weights: registry checksums match, the default head loads onto its (rebuilt) encoder, publish works."""

from __future__ import annotations

import json
import warnings
from pathlib import Path

import numpy as np

from rewarding_dino_gym.model import RewardModel
from rewarding_dino_gym.registration import REPO_WEIGHTS, default_weights
from rewarding_dino_gym.surrogate import SURROGATE_RECIPE
from rewarding_dino_gym.weights import absolute_paths, publish, verify

from .conftest import tiny_config
from .test_surrogate import GOLDEN_S16_224


def test_shipped_registry_checksums_and_default_loads(text_encoder):
    assert verify(REPO_WEIGHTS) == []
    reg = json.loads((REPO_WEIGHTS / "registry.json").read_text())
    entry = reg["models"][reg["default"]]
    assert entry["surrogate"] is True and entry["image_size"] == 224 and len(entry["tasks"]) >= 3
    assert (REPO_WEIGHTS / entry["path"] / "head.safetensors").stat().st_size < 21e6
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # rebuilding the seeded surrogate must give the fingerprint the head was trained on
        model = RewardModel.from_pretrained(default_weights(), text_encoder=text_encoder)
    assert model.config.encoder_fingerprint == entry["encoder_fingerprint"] == GOLDEN_S16_224
    assert entry["surrogate_recipe"] == model.config.surrogate_recipe == SURROGATE_RECIPE
    assert model.calibrator is not None
    assert model.config.training.score_percentiles[0] < model.config.training.score_percentiles[1]
    assert (REPO_WEIGHTS / "README.md").read_text().count(reg["default"]) >= 1


def test_shipped_files_name_no_absolute_path():
    for f in sorted(REPO_WEIGHTS.rglob("*.json")):
        assert absolute_paths(json.loads(f.read_text())) == [], f
    for f in sorted(REPO_WEIGHTS.rglob("config.json")):  # and no per-batch training losses
        assert "losses" not in json.loads(f.read_text())["metadata"].get("history_tail", {}), f
    for f in sorted(REPO_WEIGHTS.rglob("*.md")):
        text = f.read_text()
        assert "`/" not in text and "/work/" not in text and "/home/" not in text, f


def test_publish_round_trip(tmp_path, tiny_encoder, text_encoder):
    model = RewardModel.from_config(tiny_config(), image_encoder=tiny_encoder, text_encoder=text_encoder)
    model.config.metadata["dataset"] = str(tmp_path / "data" / "train")  # as older training runs recorded it
    model.save_pretrained(tmp_path / "m")
    dest = publish(tmp_path / "m", None, tmp_path / "weights", "tiny")
    shipped = json.loads((dest / "config.json").read_text())
    assert shipped["metadata"]["dataset"] == "data/train" and absolute_paths(shipped) == []
    assert json.loads((tmp_path / "weights" / "registry.json").read_text())["models"]["tiny"]["surrogate_recipe"] == 2
    assert verify(tmp_path / "weights") == []
    loaded = RewardModel.from_pretrained(dest, image_encoder=tiny_encoder, text_encoder=text_encoder)
    v = [np.random.default_rng(0).integers(0, 256, (2, 32, 32, 3), dtype=np.uint8)] * 2
    np.testing.assert_allclose(loaded.score(v, "open"), model.score(v, "open"), atol=2e-2)
    (dest / "config.json").write_text((dest / "config.json").read_text() + " ")
    assert verify(tmp_path / "weights") == ["tiny/config.json"]
    assert Path(json.loads((tmp_path / "weights" / "registry.json").read_text())["default"]) == Path("tiny")


def test_shipped_head_loads_and_scores_under_other_cpu_kernels():
    """What another CPU sees: the surrogate rebuilt with torch's generic kernels still matches the shipped head."""
    import os
    import subprocess
    import sys

    code = (
        "import warnings, numpy as np\n"
        "warnings.simplefilter('ignore')\n"
        "from rewarding_dino_gym.model import RewardModel\n"
        "from rewarding_dino_gym.registration import default_weights\n"
        "m = RewardModel.from_pretrained(default_weights())\n"
        "v = [np.random.default_rng(0).integers(0, 256, (2, 224, 224, 3), dtype=np.uint8)] * 2\n"
        "s = m.score(v, 'open the drawer')\n"
        "assert s.shape == (2,) and np.isfinite(s).all(), s\n"
        "print('OK', m.config.encoder_fingerprint)\n"
    )
    env = {**os.environ, "ATEN_CPU_CAPABILITY": "default", "OMP_NUM_THREADS": "1"}
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    assert f"OK {GOLDEN_S16_224}" in res.stdout
