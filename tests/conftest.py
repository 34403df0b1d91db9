"""Shared fixtures: tiny encoders (1-block ViT-S at 32 px) and one text encoder per session."""

from __future__ import annotations

import os
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")

import pytest

TINY = {"depth": 1}


@pytest.fixture(scope="session")
def text_encoder():
    from rewarding_dino_gym.encoders import TextEncoder

    return TextEncoder()


@pytest.fixture(scope="session")
def tiny_encoder():
    from rewarding_dino_gym.encoders import ImageEncoder

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ImageEncoder(weights="random", image_size=32, model_kwargs=TINY)


def tiny_config(**kw):
    from rewarding_dino_gym.model import RewardModelConfig
    from rewarding_dino_gym.render import RenderSpec

    size = kw.pop("image_size", 32)
    cams = kw.pop("cameras", ("gripperPOV", "corner"))
    return RewardModelConfig(image_size=size, num_views=len(cams), encoder_kwargs=dict(TINY),
                             render=RenderSpec(cameras=cams, width=size, height=size), **kw)


@pytest.fixture()
def tiny_model(tiny_encoder, text_encoder):
    from rewarding_dino_gym.model import RewardModel

    return RewardModel.from_config(tiny_config(), image_encoder=tiny_encoder, text_encoder=text_encoder)


@pytest.fixture()
def noisy_model(tiny_encoder, text_encoder):
    """A tiny model whose head weights are perturbed, so potentials differ visibly between states."""
    import torch

    from rewarding_dino_gym.model import RewardModel

    m = RewardModel.from_config(tiny_config(), image_encoder=tiny_encoder, text_encoder=text_encoder)
    g = torch.Generator().manual_seed(0)  # the same perturbation in every run, whatever ran before
    with torch.no_grad():
        for p in m.head.parameters():
            p.add_(torch.randn(p.shape, generator=g, dtype=p.dtype) * 0.05)
    return m
