"""Pick-cube: the paper's simulated Franka task (its 25th training task), on gymnasium-robotics' Franka model.

Importing this package registers the plain env, :data:`PICK_CUBE_ENV_ID` (its own dense reward, 500 steps); the
shaped and sparse ids of the task are registered with every other task's in :mod:`rewarding_dino_gym.registration`.
"""

from typing import Any

import gymnasium as gym

from rewarding_dino_gym.common.defaults import DEFAULT_MAX_STEPS

PICK_CUBE_ENV_ID = "RewardingDINO/FrankaPickCube-v0"

if PICK_CUBE_ENV_ID not in gym.registry:
    gym.register(PICK_CUBE_ENV_ID, entry_point="rewarding_dino_gym.tasks.pick_cube.env:PickCubeEnv",
                max_episode_steps=DEFAULT_MAX_STEPS)

__all__ = ["PICK_CUBE_ENV_ID", "PickCubeEnv", "PickCubeExpert"]


def __getattr__(name: str) -> Any:
    # the env and expert import MuJoCo; loaded on first use, so registering the id imports neither
    if name == "PickCubeEnv":
        from rewarding_dino_gym.tasks.pick_cube.env import PickCubeEnv  # MuJoCo; registering the id imports none

        return PickCubeEnv
    if name == "PickCubeExpert":
        from rewarding_dino_gym.tasks.pick_cube.expert import PickCubeExpert  # on first use, like PickCubeEnv

        return PickCubeExpert
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
