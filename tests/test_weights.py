"""Shipped weights: registry checksums match, the default head loads onto its (rebuilt) encoder, publish works."""

from __future__ import annotations

import hashlib
import json
import warnings
from pathlib import Path

import numpy as np
import pytest

from rewarding_dino_gym.hub.publish import absolute_paths, publish, verify
from rewarding_dino_gym.hub.registry import PACKAGE_WEIGHTS as REPO_WEIGHTS
from rewarding_dino_gym.hub.registry import default_head
from rewarding_dino_gym.model.families.dinov3 import SURROGATE_RECIPE
from rewarding_dino_gym.model.reward_model import RewardModel
from tests.conftest import tiny_config
from tests.model.test_surrogate import GOLDEN_S16


def test_shipped_registry_checksums_and_default_loads(text_encoder):
    assert verify(REPO_WEIGHTS) == []
    reg = json.loads((REPO_WEIGHTS / "registry.json").read_text())
    entry = reg["models"][reg["default"]]
    assert entry["surrogate"] is True and len(entry["tasks"]) >= 3
    assert (REPO_WEIGHTS / entry["path"] / "head.safetensors").stat().st_size < 21e6
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        # rebuilding the seeded surrogate must give the fingerprint the head was trained on
        model = RewardModel.from_pretrained(default_head(), text_encoder=text_encoder)
    golden = GOLDEN_S16[(entry["image_size"], model.config.encoder_kwargs.get("depth", 12))]
    assert model.config.encoder_fingerprint == entry["encoder_fingerprint"] == golden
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


class FakeHubApi:
    """Records what push would send to the Hub (create_repo/upload_folder are huggingface_hub.HfApi's names)."""

    def __init__(self) -> None:
        self.repos: list[tuple[str, bool]] = []
        self.uploaded: dict[str, bytes] = {}

    def create_repo(self, repo_id, repo_type="model", private=False, exist_ok=False):
        assert repo_type == "model" and exist_ok
        self.repos.append((repo_id, private))

    def upload_folder(self, repo_id, repo_type, folder_path, commit_message):
        self.uploaded = {p.name: p.read_bytes() for p in Path(folder_path).iterdir()}
        return type("CommitInfo", (), {"commit_url": f"https://huggingface.co/{repo_id}/commit/0"})()


def test_push_uploads_the_verified_files_and_a_model_card(tmp_path, tiny_encoder, text_encoder, monkeypatch):
    from rewarding_dino_gym.hub.publish import push, sha256

    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    model = RewardModel.from_config(tiny_config(), image_encoder=tiny_encoder, text_encoder=text_encoder)
    model.save_pretrained(tmp_path / "m")
    root = tmp_path / "weights"
    publish(tmp_path / "m", None, root, "tiny")
    api = FakeHubApi()
    url = push(root, "tiny", "someone/rdino-tiny", private=True, api=api)
    assert url.endswith("/commit/0") and api.repos == [("someone/rdino-tiny", True)]
    entry = json.loads((root / "registry.json").read_text())["models"]["tiny"]
    for fname, digest in entry["sha256"].items():  # the bytes that left are the registered ones
        assert hashlib.sha256(api.uploaded[fname]).hexdigest() == digest == sha256(root / "tiny" / fname)
    card = api.uploaded["README.md"].decode()
    assert card.startswith("---\nlicense: mit") and "surrogate-encoder" in card and "SURROGATE" in card
    assert json.loads(api.uploaded["registry_entry.json"])["tiny"] == entry
    (root / "tiny" / "config.json").write_text((root / "tiny" / "config.json").read_text() + " ")
    with pytest.raises(ValueError, match="checksum mismatch"):
        push(root, "tiny", "someone/rdino-tiny", api=FakeHubApi())
    with pytest.raises(ValueError, match="no registered head"):
        push(root, "nope", "someone/rdino-tiny", api=FakeHubApi())


def test_push_without_credentials_says_how_to_log_in(monkeypatch, tmp_path):
    import huggingface_hub

    from rewarding_dino_gym.hub.publish import push

    monkeypatch.delenv("HF_HUB_OFFLINE", raising=False)
    monkeypatch.setattr(huggingface_hub, "get_token", lambda: None)
    with pytest.raises(RuntimeError, match="hf auth login"):
        push(REPO_WEIGHTS, json.loads((REPO_WEIGHTS / "registry.json").read_text())["default"], "someone/x")
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    with pytest.raises(RuntimeError, match="HF_HUB_OFFLINE"):
        push(REPO_WEIGHTS, json.loads((REPO_WEIGHTS / "registry.json").read_text())["default"], "someone/x")


def test_every_shipped_head_beats_the_baselines_on_its_own_report():
    reg = json.loads((REPO_WEIGHTS / "registry.json").read_text())
    for name, entry in reg["models"].items():
        report = json.loads((REPO_WEIGHTS / entry["path"] / "report.json").read_text())
        assert report["verdict"]["beats_baselines"], (name, report["verdict"])
        assert sorted(report["trained_tasks"]) == sorted(entry["tasks"])


def test_publish_refuses_a_head_that_does_not_beat_the_baselines(tmp_path, tiny_encoder, text_encoder):
    model = RewardModel.from_config(tiny_config(), image_encoder=tiny_encoder, text_encoder=text_encoder)
    model.save_pretrained(tmp_path / "m")
    (tmp_path / "rep").mkdir()
    (tmp_path / "rep" / "report.json").write_text(json.dumps({"verdict": {
        "beats_baselines": False, "checks": {"overall_margin": False, "small_bins": True}}}))
    with pytest.raises(ValueError, match=r"does not beat the trivial baselines.*overall_margin"):
        publish(tmp_path / "m", tmp_path / "rep", tmp_path / "weights", "tiny")
    assert not (tmp_path / "weights").exists()  # nothing half-written


def test_model_card_lists_per_task_accuracy():
    from rewarding_dino_gym.hub.publish import model_card

    reg = json.loads((REPO_WEIGHTS / "registry.json").read_text())
    card = model_card(REPO_WEIGHTS, reg["default"])
    for task in reg["models"][reg["default"]]["tasks"]:
        assert f"| {task} | " in card
    with pytest.raises(ValueError, match="no registered head 'nope'"):
        model_card(REPO_WEIGHTS, "nope")


def test_shipped_head_loads_and_scores_under_other_cpu_kernels():
    """What another CPU sees: the surrogate rebuilt with torch's generic kernels still matches the shipped head."""
    import os
    import subprocess
    import sys

    code = (
        "import warnings, numpy as np\n"
        "warnings.simplefilter('ignore')\n"
        "from rewarding_dino_gym.model.reward_model import RewardModel\n"
        "from rewarding_dino_gym.hub.registry import default_head\n"
        "m = RewardModel.from_pretrained(default_head())\n"
        "n = m.config.image_size\n"
        "v = [np.random.default_rng(0).integers(0, 256, (2, n, n, 3), dtype=np.uint8)] * 2\n"
        "s = m.score(v, 'open the drawer')\n"
        "assert s.shape == (2,) and np.isfinite(s).all(), s\n"
        "print('OK', m.config.image_size, m.config.encoder_kwargs.get('depth', 12), m.config.encoder_fingerprint)\n"
    )
    env = {**os.environ, "ATEN_CPU_CAPABILITY": "default", "OMP_NUM_THREADS": "1"}
    res = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    reg = json.loads((REPO_WEIGHTS / "registry.json").read_text())
    _, size, depth, fingerprint = res.stdout.strip().splitlines()[-1].split()
    assert fingerprint == reg["models"][reg["default"]]["encoder_fingerprint"] == GOLDEN_S16[(int(size), int(depth))]


def test_publish_cli_registers_a_head_in_a_root(tmp_path, tiny_encoder, text_encoder, capsys):
    from rewarding_dino_gym.cli.heads import run
    from rewarding_dino_gym.cli.main import build_parser
    from rewarding_dino_gym.hub.registry import read_registry

    model = RewardModel.from_config(tiny_config(), image_encoder=tiny_encoder, text_encoder=text_encoder)
    model.save_pretrained(tmp_path / "m")
    root = tmp_path / "heads"
    args = build_parser().parse_args(["heads", "publish", "tiny", "--model", str(tmp_path / "m"), "--root",
                                      str(root)])
    assert run(args) == 0 and read_registry(root)["default"] == "tiny"
    assert run(build_parser().parse_args(["heads", "verify", "--root", str(root)])) == 0
    assert "all checksums match" in capsys.readouterr().out
    with pytest.raises(ValueError, match="--model are required"):
        run(build_parser().parse_args(["heads", "publish", "tiny", "--root", str(root)]))
