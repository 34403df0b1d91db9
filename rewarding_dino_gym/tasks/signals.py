"""What a :class:`~rewarding_dino_gym.tasks.spec.TaskSpec` adds to its env: the spec's success test and label in
``info`` (:class:`TaskSignals`), and the TCP read from a named MuJoCo site or body."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import gymnasium as gym
import numpy as np

if TYPE_CHECKING:  # the spec module imports this one: the type only, for annotations
    from rewarding_dino_gym.tasks.spec import TaskSpec


def mujoco_position(env: Any, kind: str, name: str) -> np.ndarray:
    import mujoco  # MuJoCo only where a TCP is read from the model: importing a spec (the ids) stays light

    from rewarding_dino_gym.rendering.renderer import mujoco_handles  # MuJoCo, as above

    model, data = mujoco_handles(env)
    obj = mujoco.mjtObj.mjOBJ_SITE if kind == "site" else mujoco.mjtObj.mjOBJ_BODY
    i = mujoco.mj_name2id(model, obj, name)
    if i < 0:
        raise ValueError(f"tcp='{kind}:{name}': the model has no {kind} named {name!r}")
    return np.asarray(data.site_xpos[i] if kind == "site" else data.xpos[i], np.float64).copy()


class TaskSignals(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Writes a :class:`~rewarding_dino_gym.tasks.spec.TaskSpec`'s success test into ``info["success"]`` and,
    when the spec's label is a callable, the label into ``info["rdino/label"]``, so every wrapper and stage reads
    one key.

    Args:
        env: the task's env.
        spec: the task.
        dense: make the label the reward (the dense baseline); the env's own reward stays in
            ``info["original_env_rew"]``.
    """

    def __init__(self, env: gym.Env, spec: TaskSpec, dense: bool = False) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, spec=spec, dense=dense)  # env.spec.make() can remake it
        super().__init__(env)
        self.task_spec, self.dense = spec, dense
        self._success, self._label = spec.success_fn(), spec.label_fn()

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """Reset the env; ``info["success"]`` is the success test's.

        Args:
            seed: passed to the env's ``reset``.
            options: passed to the env's ``reset``.

        Returns:
            The env's ``(obs, info)``.
        """
        obs, info = self.env.reset(seed=seed, options=options)
        return obs, {**info, "success": self._success(self.env, info)}

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        """Step the env; ``info`` gains ``success`` and, with a callable label, ``rdino/label``.

        Args:
            action: the env's action.

        Returns:
            ``(obs, reward, terminated, truncated, info)``; ``reward`` is the label when ``dense``.
        """
        obs, reward, terminated, truncated, info = self.env.step(action)
        info = {**info, "success": self._success(self.env, info)}
        if self._label is not None:
            info["rdino/label"] = self._label(self.env, float(reward))
            if self.dense:
                info["original_env_rew"] = float(reward)
                reward = info["rdino/label"]
        return obs, reward, terminated, truncated, info
