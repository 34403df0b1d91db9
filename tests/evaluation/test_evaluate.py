"""Evaluation end to end on a synthetic cache: report numbers, baselines, calibration, held-out tasks."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from rewarding_dino_gym.evaluation.evaluate import EvalConfig, evaluate, verdict
from rewarding_dino_gym.evaluation.report import verdict_lines
from rewarding_dino_gym.model.reward_model import RewardModel
from rewarding_dino_gym.training.loop import TrainConfig, train
from tests.synthetic import write_fake_dataset, write_synthetic_cache


@pytest.fixture(scope="module")
def trained(tmp_path_factory, tiny_encoder):
    root = tmp_path_factory.mktemp("eval")
    train_ds = write_fake_dataset(root / "train", episodes=6, steps=20)
    cache = write_synthetic_cache(train_ds, tiny_encoder, root / "train_features")
    train(TrainConfig(features=cache, out=root / "run", epochs=6, pairs_per_epoch=2048, batch_size=256,
                      val_pairs=1024, device="cpu", lr=1e-3, lr_schedule="cosine"), progress=False)
    eval_ds = write_fake_dataset(root / "eval", tasks=("drawer-open-v3", "door-open-v3", "drawer-close-v3"),
                                 episodes=4, steps=20, seed=1)
    eval_cache = write_synthetic_cache(eval_ds, tiny_encoder, root / "eval_features")
    return root, eval_ds, eval_cache


def test_report(trained, tmp_path, tiny_encoder, text_encoder):
    root, eval_ds, eval_cache = trained
    model = RewardModel.from_pretrained(root / "run" / "best", image_encoder=tiny_encoder, text_encoder=text_encoder)
    cfg = EvalConfig(model=root / "run" / "best", dataset=eval_ds, out=tmp_path / "rep", features=eval_cache,
                     pairs_per_task=3000)
    report = evaluate(cfg, model=model, progress=False)
    assert report["encoder"]["surrogate"] is True
    assert report["held_out_tasks"] == ["drawer-close-v3"] and report["held_out"] is not None
    o = report["overall"]
    assert o["accuracy"] > 0.9  # the synthetic tokens encode the reward
    assert 0.4 < o["baselines"]["policy_kind"] < 1.0 and 0 < o["baselines"]["step_index"] < 1
    assert o["tau_mean"]["expert"] > 0.8
    cal = report["calibration"]
    assert cal["isotonic"]["ece"] <= cal["raw_sigmoid_training_tau"]["ece"] + 0.02
    assert cal["temperature"] > 0
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "SURROGATE ENCODER" in text and "informative figures" in text
    v = report["verdict"]
    assert v["checks"]["overall_margin"] == (o["accuracy"] - max(o["baselines"].values()) >= 0.05)
    assert text.index("## Verdict") < text.index("## The informative figures")
    for png in ("stratified_accuracy", "tau_distributions", "reliability", "reward_curves"):
        assert (tmp_path / "rep" / f"{png}.png").stat().st_size > 5000
    assert json.loads((tmp_path / "rep" / "report.json").read_text())["tasks"][0]["pairs"] > 0
    assert not report["model"].startswith("/")
    assert not report["dataset"].startswith("/")
    # calibration goes to the report; the model directory is written only on request (shipped heads have checksums)
    assert (tmp_path / "rep" / "calibration.json").is_file()
    assert not (root / "run" / "best" / "calibration.json").exists()
    best = tmp_path / "best_copy"
    shutil.copytree(root / "run" / "best", best)
    evaluate(EvalConfig(model=best, dataset=eval_ds, out=tmp_path / "rep2", features=eval_cache, pairs_per_task=1000,
                        save_calibration=True), model=model, progress=False)
    reloaded = RewardModel.from_pretrained(best, image_encoder=tiny_encoder, text_encoder=text_encoder)
    assert reloaded.calibrator is not None
    rng = np.random.default_rng(0)
    va = [rng.integers(0, 256, (3, 32, 32, 3), dtype=np.uint8) for _ in range(2)]
    p = reloaded.preference_probability(va, va, "open the drawer")
    assert p.shape == (3,) and np.all((p >= 0) & (p <= 1))


def test_best_config_is_reported(trained, tmp_path, tiny_encoder, text_encoder):
    root, eval_ds, eval_cache = trained
    model = RewardModel.from_pretrained(root / "run" / "best", image_encoder=tiny_encoder, text_encoder=text_encoder)
    cfg = EvalConfig(model=root / "run" / "best", dataset=eval_ds, out=tmp_path / "rep", features=eval_cache,
                     pairs_per_task=1000, best_config=True)
    report = evaluate(cfg, model=model, progress=False)
    assert report["selection"].startswith("best camera configuration")
    assert "best camera configuration" in (tmp_path / "rep" / "report.md").read_text()


def test_uncalibrated_model_refuses_preference_probability(tiny_model):
    v = [np.zeros((1, 32, 32, 3), np.uint8)] * 2
    with pytest.raises(ValueError, match="no calibration; run `rdino evaluate"):
        tiny_model.preference_probability(v, v, "open the drawer")


def test_refuses_dataset_rendered_differently(trained, tmp_path, tiny_encoder, text_encoder):
    root, _, _ = trained
    other = write_fake_dataset(tmp_path / "ds48", episodes=2, steps=5, size=48)
    model = RewardModel.from_pretrained(root / "run" / "best", image_encoder=tiny_encoder, text_encoder=text_encoder)
    with pytest.raises(ValueError, match=r"rendered differently.*width"):
        evaluate(EvalConfig(model=root / "run" / "best", dataset=other, out=tmp_path / "r"), model=model,
                 progress=False)


def test_calibration_uses_the_models_training_temperature(trained, tmp_path, tiny_encoder, text_encoder):
    root, eval_ds, eval_cache = trained
    model = RewardModel.from_pretrained(root / "run" / "best", image_encoder=tiny_encoder, text_encoder=text_encoder)
    model.config.training.recipe.tau = 0.5
    report = evaluate(EvalConfig(model=root / "run" / "best", dataset=eval_ds, out=tmp_path / "t", features=eval_cache,
                                 pairs_per_task=1000), model=model, progress=False)
    assert report["calibration"]["training_tau"] == 0.5 and report["calibration"]["training_tau_recorded"]
    assert "sigmoid(ds / 0.5)" in (tmp_path / "t" / "report.md").read_text()


def test_score_rows_feeds_the_head_on_the_models_device(trained, tiny_encoder, text_encoder):
    import torch

    from rewarding_dino_gym.evaluation.evaluate import score_rows
    from rewarding_dino_gym.features.embed import FeatureCache

    root, _, eval_cache = trained
    model = RewardModel.from_pretrained(root / "run" / "best", image_encoder=tiny_encoder, text_encoder=text_encoder)
    seen = []
    real = model.head.forward

    def spy(tokens, goal):
        seen.append((tokens.device, tokens.dtype))
        return real(tokens, goal)

    model.head.forward = spy
    cache = FeatureCache(eval_cache)
    out = score_rows(model, cache, cache.rows[:10], "corner", ["open the drawer"])
    assert out["open the drawer"].shape == (10,)
    assert seen and all(d == model.device and t == torch.float16 for d, t in seen)  # no host float32 copy


def test_verdict_names_where_the_model_loses():
    def block(model, bins):
        return {"accuracy": model, "pairs": 10,
                "stratified": [{"lo": lo, "hi": hi, "pairs": 5, "accuracy": a} for lo, hi, a, _ in bins],
                "baselines": {"policy_kind": 0.7, "step_index": 0.6, "policy_then_step": 0.8},
                "baselines_stratified": {k: [{"accuracy": b} for *_, b in bins]
                                         for k in ("policy_kind", "step_index", "policy_then_step")},
                "tau_mean": {"random": 0.35, "expert": 0.7}}

    good = verdict(block(0.86, [(0.01, 0.02, 0.6, 0.55), (0.06, 0.1, 0.7, 0.65), (0.1, 0.2, 0.5, 0.9)]))
    assert good["beats_baselines"] and good["best_baseline"] == "policy_then_step"  # bins >= 0.1 do not count
    bad = verdict(block(0.84, [(0.01, 0.02, 0.5, 0.55), (0.06, 0.1, 0.7, 0.65)]))
    assert not bad["beats_baselines"] and bad["failing_bins"] == ["[0.01, 0.02)"]
    assert not bad["checks"]["overall_margin"] and bad["checks"]["tau_random"]
    assert verdict_lines(bad)[2].startswith("**Does NOT beat every trivial baseline**: overall margin; small bins")
    low_tau = block(0.86, [(0.01, 0.02, 0.6, 0.55)])
    low_tau["tau_mean"] = {"random": 0.2, "expert": 0.7}
    only_tau = verdict(low_tau)
    assert not only_tau["beats_baselines"]  # the tau goals still count in the verdict...
    assert verdict_lines(only_tau)[2] == ("**Beats every trivial baseline's accuracy, but misses the tau goals**: "
                                          "tau random.")  # ...but are not called a baseline
    assert verdict_lines(good)[2] == "**Beats every trivial baseline** by the goals below."


def test_saved_policy_states_get_their_own_section_and_voc_is_reported(trained, tmp_path, tiny_encoder,
                                                                        text_encoder):
    root, _, _ = trained
    model = RewardModel.from_pretrained(root / "run" / "best", image_encoder=tiny_encoder, text_encoder=text_encoder)
    ds = write_fake_dataset(tmp_path / "eval", tasks=("drawer-open-v3", "door-open-v3"), episodes=4, steps=20,
                            seed=2, saved_policy_episodes=3)
    cache = write_synthetic_cache(ds, tiny_encoder, tmp_path / "features")
    report = evaluate(EvalConfig(model=root / "run" / "best", dataset=ds, out=tmp_path / "rep", features=cache,
                                 pairs_per_task=2000), model=model, progress=False)
    for t in report["tasks"]:
        ps = t["policy_states"]
        assert ps["episodes"] == 3 and ps["frames"] == 60 and ps["pairs"] > 100
        assert ps["accuracy"] > 0.8  # the synthetic tokens encode the reward, for these states too
        assert abs(ps["overrating"]) < 0.2 and len(t["tau"]["policy"]) == 3
        assert t["voc"]["trajectories"] == 2 and t["voc"]["mean"] > 0.8  # experts' scores rise with time
    o = report["overall"]
    assert o["policy_states"]["tasks"] == ["drawer-open-v3", "door-open-v3"] and o["voc"] > 0.8
    assert report["calibration"]["policy_states"]["pairs"] == o["policy_states"]["pairs"]
    text = (tmp_path / "rep" / "report.md").read_text()
    assert "## Saved-policy states" in text and "VOC (Spearman" in text
    saved = json.loads((tmp_path / "rep" / "report.json").read_text())
    assert "_pairs" not in saved["tasks"][0]["policy_states"]


def test_no_policy_section_without_saved_policy_states(trained, tmp_path, tiny_encoder, text_encoder):
    root, eval_ds, eval_cache = trained
    model = RewardModel.from_pretrained(root / "run" / "best", image_encoder=tiny_encoder, text_encoder=text_encoder)
    report = evaluate(EvalConfig(model=root / "run" / "best", dataset=eval_ds, out=tmp_path / "rep",
                                 features=eval_cache, pairs_per_task=500), model=model, progress=False)
    assert all(t["policy_states"] is None and "policy" not in t["tau"] for t in report["tasks"])
    assert "policy_states" not in report["overall"] and "policy_states" not in report["calibration"]
    assert "Saved-policy states" not in (tmp_path / "rep" / "report.md").read_text()
