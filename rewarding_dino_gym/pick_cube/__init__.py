"""Pick-cube: the paper's simulated Franka task (its 25th training task), on gymnasium-robotics' Franka model.

Importing this package registers the plain env, :data:`PICK_CUBE_ENV_ID` (its own dense reward, 500 steps); the
shaped and sparse ids of the task are registered with every other task's in :mod:`rewarding_dino_gym.registration`.
"""

import gymnasium as gym

from .env import PickCubeEnv
from .expert import PickCubeExpert

PICK_CUBE_ENV_ID = "RewardingDINO/FrankaPickCube-v0"

if PICK_CUBE_ENV_ID not in gym.registry:
    gym.register(PICK_CUBE_ENV_ID, entry_point="rewarding_dino_gym.pick_cube.env:PickCubeEnv", max_episode_steps=500)

__all__ = ["PICK_CUBE_ENV_ID", "PickCubeEnv", "PickCubeExpert"]
