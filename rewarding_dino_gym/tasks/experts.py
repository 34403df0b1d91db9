"""The experts a :class:`~rewarding_dino_gym.tasks.spec.TaskSpec` can name besides a scripted one: a plain
``obs -> action`` callable, or a saved Stable-Baselines3 model (``sb3:<ALGO>:<path.zip>``), both behind
Meta-World's policies' ``get_action`` interface."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np


class CallablePolicy:
    """A plain ``obs -> action`` callable as an expert (``get_action``, Meta-World's policies' interface).

    Args:
        f: the policy.
    """

    def __init__(self, f: Callable[[Any], Any]) -> None:
        self.f = f

    def get_action(self, obs: Any) -> np.ndarray:
        """The policy's action.

        Args:
            obs: the observation.

        Returns:
            ``f(obs)`` as float32.
        """
        return np.asarray(self.f(obs), np.float32)


def sb3_parts(ref: str, default_algo: str = "PPO") -> tuple[str, str]:
    """The algorithm and file of an SB3 expert reference.

    Args:
        ref: ``sb3:<ALGO>:path.zip``, or a bare ``path.zip``.
        default_algo: the algorithm of a bare path.

    Returns:
        ``(ALGO, path)``.

    Example:
        >>> sb3_parts("sb3:SAC:runs/expert.zip"), sb3_parts("expert.zip")
        (('SAC', 'runs/expert.zip'), ('PPO', 'expert.zip'))
    """
    if ref.startswith("sb3:"):
        _, algo, path = (ref.split(":", 2) + ["", ""])[:3]
        return algo, path
    return default_algo, ref


class SB3Expert:
    """A saved Stable-Baselines3 model as an expert, acting deterministically (``sb3:<ALGO>:<path.zip>``).

    Args:
        model: the SB3 model.
    """

    def __init__(self, model: Any) -> None:
        self.model = model

    @classmethod
    def load(cls, ref: str) -> SB3Expert:
        """The expert of a saved model, loaded on the CPU.

        Args:
            ref: ``sb3:<ALGO>:<path.zip>``.

        Returns:
            The expert.

        Raises:
            ValueError: ``ALGO`` is not an SB3 algorithm, or no path is given.
            FileNotFoundError: no file at the path.
        """
        algo, path = sb3_parts(ref)
        import stable_baselines3  # heavy (torch), and only for SB3 experts

        if not hasattr(stable_baselines3, algo) or not path:
            raise ValueError(f"expert={ref!r}: write 'sb3:<ALGO>:<path.zip>' with an SB3 algorithm (PPO, SAC, ...)")
        if not Path(path).is_file():
            raise FileNotFoundError(f"expert={ref!r}: no saved model at {path!r}")
        return cls(getattr(stable_baselines3, algo).load(path, device="cpu"))

    def get_action(self, obs: Any) -> np.ndarray:
        """The model's deterministic action.

        Args:
            obs: the observation.

        Returns:
            The action, float32.
        """
        return np.asarray(self.model.predict(obs, deterministic=True)[0], np.float32)
