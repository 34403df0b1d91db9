"""Ensembles of heads over one encoder: each member normalised by its own percentiles, mean - k * std, saved and
loaded as one model directory, refused across encoders, and used by the shaping wrappers like any head."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pytest
import torch

from rewarding_dino_gym.cli.main import main
from rewarding_dino_gym.model.ensemble import EnsembleConfig, EnsembleMember, make_ensemble
from rewarding_dino_gym.model.reward_model import RewardModel
from rewarding_dino_gym.shaping.potentials import ModelPotential
from tests.conftest import tiny_config

PROMPT = "open the drawer"


def member(tiny_encoder, text_encoder, seed: int, percentiles: tuple[float, float]) -> RewardModel:
    """A tiny head of its own seed, its percentiles set (as rdino train records them)."""
    model = RewardModel.from_config(tiny_config(seed=seed), image_encoder=tiny_encoder, text_encoder=text_encoder)
    with torch.no_grad():
        for p in model.head.parameters():
            p.add_(torch.randn_like(p) * 0.3)  # a fresh head scores every state about alike
    model.config.training.score_percentiles = list(percentiles)
    model.config.training.tasks = ["drawer-open-v3", "window-close-v3"] if seed == 1 else ["drawer-open-v3"]
    return model


@pytest.fixture()
def members(tiny_encoder, text_encoder):
    return [member(tiny_encoder, text_encoder, 1, (-0.5, 0.5)), member(tiny_encoder, text_encoder, 2, (0.1, 0.3))]


def views(n: int = 6) -> list[np.ndarray]:
    rng = np.random.default_rng(0)
    return [rng.integers(0, 255, (n, 32, 32, 3), dtype=np.uint8) for _ in range(2)]


@pytest.mark.parametrize("pessimism", [0.0, 1.0, 2.5])
def test_the_ensemble_scores_mean_minus_k_std_of_normalised_members(members, pessimism):
    ens = make_ensemble(members, ["a", "b"], pessimism)
    z = np.stack([(m.score(views(), PROMPT) - lo) / (hi - lo)
                  for m, (lo, hi) in zip(members, [(-0.5, 0.5), (0.1, 0.3)])])
    want = z.mean(0) - pessimism * z.std(0)
    got = ens.score(views(), PROMPT)
    assert np.abs(got - want).max() < 1e-5 and np.ptp(want) > 1e-3  # float32 heads; states scored apart
    if pessimism == 1.0:  # with two members, mean - std is their minimum
        assert np.abs(got - z.min(0)).max() < 1e-5
    assert ens.config.training.tasks == ["drawer-open-v3"]  # the tasks every member was trained on
    assert ens.config.training.score_percentiles == [0.0, 1.0]


def test_an_ensemble_saves_and_loads_as_one_model_directory(members, tmp_path, tiny_encoder, text_encoder):
    ens = make_ensemble(members, ["a", "b"], 0.5)
    ens.save_pretrained(tmp_path / "ens")
    saved = json.loads((tmp_path / "ens" / "config.json").read_text())
    assert [m["name"] for m in saved["ensemble"]["members"]] == ["a", "b"] and saved["ensemble"]["pessimism"] == 0.5
    back = RewardModel.from_pretrained(tmp_path / "ens", image_encoder=tiny_encoder, text_encoder=text_encoder)
    np.testing.assert_array_equal(back.score(views(), PROMPT), ens.score(views(), PROMPT))
    members[0].save_pretrained(tmp_path / "single")  # a single head's config carries no ensemble key
    assert "ensemble" not in json.loads((tmp_path / "single" / "config.json").read_text())


def test_the_shaping_potential_of_an_ensemble_is_its_score(members):
    """score_percentiles [0, 1]: the wrapper's normalisation leaves the ensemble's normalised score as it is."""
    ens = make_ensemble(members, ["a", "b"], 1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # outside-training note for the tiny heads
        pot = ModelPotential(ens, PROMPT)
    v = views(3)
    frames = [[v[0][i], v[1][i]] for i in range(3)]
    np.testing.assert_allclose(pot.from_frames(frames), ens.score(v, PROMPT), atol=1e-6)


def test_members_of_other_encoders_or_ensembles_are_refused(members, text_encoder):
    from rewarding_dino_gym.model.encoders import ImageEncoder

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        other = ImageEncoder(weights="random", image_size=32, seed=9, model_kwargs={"depth": 1})
    stranger = RewardModel.from_config(tiny_config(seed=3), image_encoder=other, text_encoder=text_encoder)
    stranger.config.training.score_percentiles = [0.0, 1.0]
    with pytest.raises(ValueError, match="'c' has encoder fingerprint .* share one encoder pass"):
        make_ensemble([members[0], stranger], ["a", "c"])
    with pytest.raises(ValueError, match="at least 2 member heads"):
        make_ensemble(members[:1], ["a"])
    with pytest.raises(ValueError, match="is an ensemble itself"):
        make_ensemble([members[0], make_ensemble(members, ["a", "b"])], ["a", "ab"])
    with pytest.raises(ValueError, match="pessimism must be >= 0"):
        EnsembleConfig(tuple(EnsembleMember(n, (0.0, 1.0), members[0].config.head) for n in "ab"), -1.0)


def test_rdino_heads_ensemble_writes_a_loadable_model(members, tmp_path, tiny_encoder, text_encoder):
    for name, m in zip("ab", members):
        m.save_pretrained(tmp_path / name)
    assert main(["heads", "ensemble", "--members", str(tmp_path / "a"), str(tmp_path / "b"), "--pessimism", "1",
                 "--model", str(tmp_path / "ens")]) == 0
    back = RewardModel.from_pretrained(tmp_path / "ens", image_encoder=tiny_encoder, text_encoder=text_encoder)
    assert back.config.ensemble.pessimism == 1.0
    np.testing.assert_allclose(back.score(views(), PROMPT), make_ensemble(members, ["a", "b"], 1.0).score(
        views(), PROMPT), atol=1e-6)
    assert main(["heads", "ensemble", "--members", str(tmp_path / "a"), "--model", str(tmp_path / "x")]) == 2
