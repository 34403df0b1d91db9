"""Pick-cube: the paper's simulated Franka task (its 25th training task), on gymnasium-robotics' Franka model."""

from .env import PickCubeEnv
from .expert import PickCubeExpert

__all__ = ["PickCubeEnv", "PickCubeExpert"]
