"""Fixtures of the research scripts' tests (``research.*``, imported as modules: the repository root is on sys.path)."""

from __future__ import annotations

import warnings
from pathlib import Path

import pytest

from rewarding_dino_gym.model.reward_model import RewardModel
from tests.conftest import tiny_config


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A tiny random head saved as a model directory (the learned-potential runs' ``weights``)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the random-init encoder's surrogate warning
        model = RewardModel.from_config(tiny_config())
    path = tmp_path_factory.mktemp("w") / "model"
    model.save_pretrained(path)
    return path
