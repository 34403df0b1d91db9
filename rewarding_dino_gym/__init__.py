"""rewarding_dino_gym: learned, language-conditioned, image-based dense rewards (Rewarding DINO) for Gymnasium.

Heavy dependencies (torch, timm, sentence-transformers, SB3, MuJoCo) load only when a class that needs them is
used, so ``import rewarding_dino_gym`` stays fast and does nothing but register the ids (the MuJoCo/triton
setup of :mod:`.rendering.headless_gl` runs when a module that renders is first imported).
"""

from __future__ import annotations

import importlib
from typing import Any

from rewarding_dino_gym._deprecated import install
from rewarding_dino_gym.registration import register_envs

__version__ = "0.3.0"

# The public API, one name per job (each has a page in the docs' API reference). Loaded on first use.
_LAZY = {
    # gymnasium: one env, one vector env (``gym.make`` / ``gym.make_vec`` of a registered id build the same)
    "make_shaped": ("rewarding_dino_gym.make", "make_shaped"),
    "make_shaped_vec": ("rewarding_dino_gym.make", "make_shaped_vec"),
    # a task's reward head, loaded once per process (what the ids and make_shaped use)
    "model_for_task": ("rewarding_dino_gym.hub.load", "model_for_task"),
    "PBRSRewardWrapper": ("rewarding_dino_gym.shaping.pbrs", "PBRSRewardWrapper"),
    "PBRSVectorWrapper": ("rewarding_dino_gym.shaping.gym_vector", "PBRSVectorWrapper"),
    "RenderViews": ("rewarding_dino_gym.shaping.views", "RenderViews"),
    # Stable-Baselines3: the VecEnvWrapper, and SB3 on a gymnasium vector env
    "PBRSVecEnvWrapper": ("rewarding_dino_gym.shaping.sb3", "PBRSVecEnvWrapper"),
    "SB3VecEnv": ("rewarding_dino_gym.shaping.sb3", "SB3VecEnv"),
    # TorchRL (extra [torchrl]): the transform
    "PBRSTransform": ("rewarding_dino_gym.shaping.torchrl_transform", "PBRSTransform"),
    "ShapingDiagnostics": ("rewarding_dino_gym.shaping.diagnostics", "ShapingDiagnostics"),
    # the reward model and its parts
    "RewardModel": ("rewarding_dino_gym.model.reward_model", "RewardModel"),
    "RewardModelConfig": ("rewarding_dino_gym.model.reward_model", "RewardModelConfig"),
    "EncoderMismatchError": ("rewarding_dino_gym.model.reward_model", "EncoderMismatchError"),
    "ImageEncoder": ("rewarding_dino_gym.model.encoders", "ImageEncoder"),
    "TextEncoder": ("rewarding_dino_gym.model.text_encoder", "TextEncoder"),
    "RewardHead": ("rewarding_dino_gym.model.head", "RewardHead"),
    "HeadConfig": ("rewarding_dino_gym.model.head", "HeadConfig"),
    "ranknet_loss": ("rewarding_dino_gym.training.losses", "ranknet_loss"),
    "RenderSpec": ("rewarding_dino_gym.rendering.renderer", "RenderSpec"),
    "MultiViewRenderer": ("rewarding_dino_gym.rendering.renderer", "MultiViewRenderer"),
    # tasks: your own env as data, and its ids
    "TaskSpec": ("rewarding_dino_gym.tasks.spec", "TaskSpec"),
    "get_task": ("rewarding_dino_gym.tasks.catalogue", "get_task"),
    "register_task": ("rewarding_dino_gym.registration", "register_task"),
    "register_head_tasks": ("rewarding_dino_gym.registration", "register_head_tasks"),
    "PickCubeEnv": ("rewarding_dino_gym.tasks.pick_cube.env", "PickCubeEnv"),
    "PickCubeExpert": ("rewarding_dino_gym.tasks.pick_cube.expert", "PickCubeExpert"),
    # the warnings a user may want to filter (light: importing them loads no torch)
    "SurrogateHeadWarning": ("rewarding_dino_gym.common.warning_types", "SurrogateHeadWarning"),
    "SurrogateEncoderWarning": ("rewarding_dino_gym.common.warning_types", "SurrogateEncoderWarning"),
    "OutsideTrainingWarning": ("rewarding_dino_gym.common.warning_types", "OutsideTrainingWarning"),
}
__all__ = sorted(_LAZY)


def _register() -> None:
    # install the 0.2 module paths' finder (rewarding_dino_gym._deprecated), then register the ids

    install()
    register_envs()


_register()


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rewarding_dino_gym' has no attribute {name!r}")
