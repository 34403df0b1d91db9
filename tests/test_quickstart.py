"""rdino quickstart: the paper preset end to end in a tiny dry run (512 px, paper tasks, tiny counts)."""

from __future__ import annotations

import json

from rewarding_dino_gym.cli.main import main
from rewarding_dino_gym.model.reward_model import RewardModel


def test_paper_preset_dry_run(tmp_path, capsys):
    assert main(["quickstart", "--out", str(tmp_path), "--preset", "paper", "--dry-run", "--workers", "1"]) == 0
    out = capsys.readouterr().out
    assert "DRY RUN of preset 'paper'" in out and "SEEDED SURROGATE" in out and "RewardingDINO/" in out
    summary = json.loads((tmp_path / "quickstart.json").read_text())
    assert summary["surrogate"] is True and 0 <= summary["eval_accuracy"] <= 1
    cfg = RewardModel.load_config(tmp_path / "run" / "best")
    assert cfg.image_size == 512 and cfg.training.recipe.preset == "paper" and cfg.surrogate
    assert cfg.encoder_kwargs == {"depth": 1}  # the dry run's tiny encoder, recorded like any other
    assert cfg.training.tasks == ["assembly-v3", "disassemble-v3"]
    report = (tmp_path / "report" / "report.md").read_text()
    assert "best camera configuration" in report and "SURROGATE" in report
    assert (tmp_path / "run" / "best" / "calibration.json").is_file()  # the quickstart owns its model dir
    assert set(summary["minutes_per_stage"]) == {"collect", "collect_eval", "embed", "train", "evaluate"}
    # re-running skips the finished stages (collection, embedding, training resume at their ends)
    assert main(["quickstart", "--out", str(tmp_path), "--preset", "paper", "--dry-run", "--workers", "1"]) == 0
    assert json.loads((tmp_path / "quickstart.json").read_text())["best_val_accuracy"] == summary["best_val_accuracy"]
