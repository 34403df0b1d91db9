"""rewarding_dino_gym: learned, language-conditioned, image-based dense rewards (Rewarding DINO) for Gymnasium.

Heavy dependencies (torch, timm, sentence-transformers, SB3, MuJoCo) load only when a class that needs them is
used, so ``import rewarding_dino_gym`` stays fast and does nothing but register the ids (the MuJoCo/triton
setup of :mod:`._compat` runs when a module that renders is first imported).
"""

from __future__ import annotations

from typing import Any

__version__ = "0.1.0"

_LAZY = {
    "RewardModel": ("rewarding_dino_gym.model", "RewardModel"),
    "RewardModelConfig": ("rewarding_dino_gym.model", "RewardModelConfig"),
    "EncoderMismatchError": ("rewarding_dino_gym.model", "EncoderMismatchError"),
    "ImageEncoder": ("rewarding_dino_gym.encoders", "ImageEncoder"),
    "TextEncoder": ("rewarding_dino_gym.encoders", "TextEncoder"),
    "RewardHead": ("rewarding_dino_gym.head", "RewardHead"),
    "HeadConfig": ("rewarding_dino_gym.head", "HeadConfig"),
    "ranknet_loss": ("rewarding_dino_gym.losses", "ranknet_loss"),
    "RenderSpec": ("rewarding_dino_gym.render", "RenderSpec"),
    "MultiViewRenderer": ("rewarding_dino_gym.render", "MultiViewRenderer"),
    "PBRSRewardWrapper": ("rewarding_dino_gym.shaping", "PBRSRewardWrapper"),
    "PBRSVecEnvWrapper": ("rewarding_dino_gym.vec_shaping", "PBRSVecEnvWrapper"),
    "make_shaped_vec_env": ("rewarding_dino_gym.vec_shaping", "make_shaped_vec_env"),
    "RenderViews": ("rewarding_dino_gym.shaping", "RenderViews"),
    "PBRSVectorWrapper": ("rewarding_dino_gym.vector", "PBRSVectorWrapper"),
    "make_shaped_vector_env": ("rewarding_dino_gym.vector", "make_shaped_vector_env"),
    "SB3VecEnv": ("rewarding_dino_gym.sb3", "SB3VecEnv"),
    "ShapingDiagnostics": ("rewarding_dino_gym.diagnostics", "ShapingDiagnostics"),
    "PickCubeEnv": ("rewarding_dino_gym.pick_cube.env", "PickCubeEnv"),
    "PickCubeExpert": ("rewarding_dino_gym.pick_cube.expert", "PickCubeExpert"),
    "TaskSpec": ("rewarding_dino_gym.task_spec", "TaskSpec"),
    "get_task": ("rewarding_dino_gym.tasks", "get_task"),
    "register_task": ("rewarding_dino_gym.registration", "register_task"),
    "register_head_tasks": ("rewarding_dino_gym.registration", "register_head_tasks"),
}

__all__ = sorted(_LAZY)


def _register() -> None:
    from .registration import register_envs

    register_envs()


_register()


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        import importlib

        module, attr = _LAZY[name]
        value = getattr(importlib.import_module(module), attr)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rewarding_dino_gym' has no attribute {name!r}")
