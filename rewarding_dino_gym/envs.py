"""Meta-World helpers: making MT1 envs, the TCP position, experts."""

from __future__ import annotations

import os
from typing import Any

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")


def make_metaworld_env(task: str, seed: int = 0, max_episode_steps: int | None = None,
                       record_episode_statistics: bool = False, **kwargs: Any) -> Any:
    """One Meta-World v3 MT1 env without rendering (we render ourselves; see render.py).

    ``seed`` fixes the env's randomness (Meta-World draws one of 50 object/goal variants per reset from it).
    Meta-World's ``gym.make`` wraps its env in ``RecordEpisodeStatistics``; that inner one records the *unshaped*
    return and makes a user's own ``RecordEpisodeStatistics`` (CleanRL's stack) assert at the first episode end,
    so it is taken out unless ``record_episode_statistics``.
    """
    import gymnasium as gym
    import metaworld  # noqa: F401  (registers Meta-World/MT1)

    names = metaworld_task_names()
    if task not in names:
        raise ValueError(f"unknown Meta-World task {task!r}; v3 tasks are e.g. {names[:5]} ... ({len(names)} in all)")
    # Meta-World's goal dims violate its own observation space (see README); the passive checker would repeat
    # that warning from every env and worker without telling anything new.
    kwargs.setdefault("disable_env_checker", True)
    env = gym.make("Meta-World/MT1", env_name=task, seed=int(seed), max_episode_steps=max_episode_steps,
                   terminate_on_success=False, **kwargs)
    return env if record_episode_statistics else without_episode_statistics(env)


def without_episode_statistics(env: Any) -> Any:
    """``env`` with every ``RecordEpisodeStatistics`` unlinked from its wrapper chain (for envs made here)."""
    import gymnasium as gym

    outer = env
    while isinstance(outer, gym.Wrapper):
        inner = outer.env
        if isinstance(inner, gym.wrappers.RecordEpisodeStatistics):
            outer.env = inner.env
            continue
        outer = inner
    if isinstance(env, gym.wrappers.RecordEpisodeStatistics):
        return env.env
    return env


def metaworld_task_names() -> list[str]:
    import metaworld

    return sorted(metaworld.MT1.ENV_NAMES) if hasattr(metaworld.MT1, "ENV_NAMES") else sorted(
        metaworld.ALL_V3_ENVIRONMENTS)


def tcp_position(env: Any) -> np.ndarray:
    """Tool-centre point (between the fingers), metres."""
    return np.asarray(env.unwrapped.tcp_center, dtype=np.float64).copy()


def expert_policy(task: str) -> Any:
    from metaworld.policies import ENV_POLICY_MAP

    if task not in ENV_POLICY_MAP:
        raise ValueError(f"no scripted expert for {task!r}")
    return ENV_POLICY_MAP[task]()
