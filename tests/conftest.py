"""Shared fixtures: tiny encoders (1-block ViT-S at 32 px) and one text encoder per session."""

from __future__ import annotations

import os
import random
import tempfile
import warnings

os.environ.setdefault("MUJOCO_GL", "egl")
os.environ.setdefault("HF_HUB_OFFLINE", "1")
# the int8 path exports an ONNX graph per tiny encoder: into a temporary directory, never the user's ~/.cache (kept
# between runs on one machine, and checked by its sha256 sidecar when reused)
os.environ.setdefault("RDINO_ONNX_CACHE", os.path.join(tempfile.gettempdir(), f"rdino-test-onnx-{os.getuid()}"))

# gymnasium_robotics and metaworld register gymnasium ids when imported: imported once here, before any test
# snapshots the registry (the fixture below removes what a test registers, so ids registered by a first import
# inside a test would go)
import gymnasium as gym
import gymnasium_robotics  # noqa: F401
import metaworld  # noqa: F401
import numpy as np
import pytest
import torch

import rewarding_dino_gym  # noqa: F401
from rewarding_dino_gym.tasks import catalogue as _tasks

TINY = {"depth": 1}


def pytest_report_header(config):
    """The CPU kind in the header of every run (CI's log too): float kernels and bf16 speed depend on it."""
    from rewarding_dino_gym.model.precision import cpu_kind_line

    return cpu_kind_line(probe_libraries=False)


@pytest.fixture(autouse=True)
def _process_state_is_restored():
    """Every test starts from the same process-wide state, whatever ran before it.

    torch's thread count picks the float kernels (a test that left it at 1 made every later test run on one of the
    two cores, with other float sums), so a test that changes it and does not put it back fails here. The global
    RNGs, the environment variables, gymnasium's registry and the package's own task registry are restored
    silently: a test may use them, but not hand them on.
    """
    threads = torch.get_num_threads()
    rngs = torch.random.get_rng_state(), np.random.get_state(), random.getstate()
    environ = dict(os.environ)
    registry = dict(gym.registry)
    user_tasks = dict(_tasks._REGISTERED)
    yield
    left = torch.get_num_threads()
    torch.set_num_threads(threads)
    torch.random.set_rng_state(rngs[0])
    np.random.set_state(rngs[1])
    random.setstate(rngs[2])
    os.environ.clear()
    os.environ.update(environ)
    for key in set(gym.registry) - set(registry):
        del gym.registry[key]
    gym.registry.update(registry)
    _tasks._REGISTERED.clear()
    _tasks._REGISTERED.update(user_tasks)
    if left != threads:
        pytest.fail(f"the test left torch.get_num_threads() at {left} (was {threads}); restore it (e.g. "
                    "try/finally around torch.set_num_threads), or later tests run on other kernels")


@pytest.fixture(scope="session")
def text_encoder():
    from rewarding_dino_gym.model.encoders import TextEncoder

    return TextEncoder()


@pytest.fixture(scope="session")
def tiny_encoder():
    from rewarding_dino_gym.model.encoders import ImageEncoder

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return ImageEncoder(weights="random", image_size=32, model_kwargs=TINY)


def tiny_config(**kw):
    """A config of the tiny encoder; ``image_size``, ``cameras`` and the encoder's ``encoder_weights``/``name``
    may be given, the rest are RewardModelConfig's own fields."""
    from rewarding_dino_gym.model.encoders import EncoderSpec
    from rewarding_dino_gym.model.reward_model import RewardModelConfig
    from rewarding_dino_gym.rendering.spec import RenderSpec

    size = kw.pop("image_size", 32)
    cams = kw.pop("cameras", ("gripperPOV", "corner"))
    enc = {"image_size": size, "model_kwargs": dict(TINY), **({"weights": kw.pop("encoder_weights")}
                                                           if "encoder_weights" in kw else {}),
           **({"name": kw.pop("encoder_name")} if "encoder_name" in kw else {})}
    return RewardModelConfig(encoder=EncoderSpec(**enc), num_views=len(cams),
                             render=RenderSpec(cameras=cams, width=size, height=size), **kw)


@pytest.fixture()
def tiny_model(tiny_encoder, text_encoder):
    from rewarding_dino_gym.model.reward_model import RewardModel

    return RewardModel.from_config(tiny_config(), image_encoder=tiny_encoder, text_encoder=text_encoder)


@pytest.fixture()
def noisy_model(tiny_encoder, text_encoder):
    """A tiny model whose head weights are perturbed, so potentials differ visibly between states."""
    import torch

    from rewarding_dino_gym.model.reward_model import RewardModel

    m = RewardModel.from_config(tiny_config(), image_encoder=tiny_encoder, text_encoder=text_encoder)
    g = torch.Generator().manual_seed(0)  # the same perturbation in every run, whatever ran before
    with torch.no_grad():
        for p in m.head.parameters():
            p.add_(torch.randn(p.shape, generator=g, dtype=p.dtype) * 0.05)
    return m
