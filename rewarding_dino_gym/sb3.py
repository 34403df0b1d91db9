"""SB3 on gymnasium vector envs: :class:`SB3VecEnv` lets SB3 train on ``gym.make_vec`` of a registered id.

``gym.make_vec("RewardingDINO/<task>-v3", n)`` returns a batched :class:`~.vector.PBRSVectorWrapper` (one encoder
pass per vector step), a gymnasium ``VectorEnv``; SB3 algorithms take their own ``VecEnv``. Build the vector env
with ``autoreset_mode=SAME_STEP`` (SB3's semantics: a finished sub-env is reset inside ``step``, its last
observation in ``info["terminal_observation"]``) and wrap it here.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from .shaping import NS
from .vector import SHAPING_KEYS, env_info, sub_obs

STEP_KEYS = (*SHAPING_KEYS, f"{NS}/prompt")  # what a shaping vector wrapper records about the step itself


class SB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a gymnasium ``VectorEnv`` whose autoreset mode is ``SAME_STEP``.

    Seeding follows SB3: ``seed(s)`` (PPO's ``seed=`` calls it) makes the next ``reset`` pass ``s + i`` to sub-env
    i. Each step's ``infos[i]`` is sub-env i's info of the state it reached (for a finished sub-env, gymnasium's
    ``final_info``), with ``terminal_observation`` and ``TimeLimit.truncated`` where SB3 expects them; the new
    episode's reset info goes to ``reset_infos[i]``.

    Example:
        >>> import gymnasium as gym, rewarding_dino_gym
        >>> from gymnasium.vector import AutoresetMode
        >>> from stable_baselines3 import PPO
        >>> from stable_baselines3.common.vec_env import VecMonitor
        >>> envs = gym.make_vec("RewardingDINO/window-close-v3", num_envs=2, potential="analytic",
        ...                     autoreset_mode=AutoresetMode.SAME_STEP)
        >>> venv = VecMonitor(SB3VecEnv(envs))  # episode returns of the shaped reward
        >>> _ = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, seed=0).learn(32)
        >>> venv.close()
    """

    def __init__(self, env: VectorEnv) -> None:
        mode = env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if mode != AutoresetMode.SAME_STEP:
            raise ValueError(f"SB3VecEnv needs a vector env with autoreset_mode=SAME_STEP (SB3 resets a finished "
                             f"sub-env within the same step), got {mode}: pass autoreset_mode="
                             "gym.vector.AutoresetMode.SAME_STEP to gym.make_vec (or vector_kwargs= for sync/async)")
        self.env = env  # before VecEnv.__init__, which reads the sub-envs' render_mode through get_attr
        self._actions: np.ndarray | None = None
        super().__init__(env.num_envs, env.single_observation_space, env.single_action_space)

    def reset(self) -> Any:
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and all(o == self._options[0] for o in self._options) else {}
        obs, info = self.env.reset(seed=seeds, options=options or None)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [env_info(info, i) for i in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_async(actions) must come before step_wait()")
        obs, rewards, terminated, truncated, info = self.env.step(self._actions)
        self._actions = None
        dones = np.logical_or(terminated, truncated)
        infos = [env_info(info, i) for i in range(self.num_envs)]
        for i in np.flatnonzero(dones):
            self.reset_infos[i] = {k: v for k, v in infos[i].items() if k not in STEP_KEYS}
            # SAME_STEP: info holds the new episode's reset info, final_info the reached state's; the shaping
            # wrappers' per-step keys (rewards of this step) stay with the step
            infos[i] = {**env_info(info.get("final_info", {}), i),
                        **{k: v for k, v in infos[i].items() if k in STEP_KEYS}}
            infos[i]["terminal_observation"] = sub_obs(info["final_obs"], i)
        for i, info_i in enumerate(infos):
            info_i["TimeLimit.truncated"] = bool(truncated[i] and not terminated[i])
        return obs, np.asarray(rewards, np.float32), dones, infos

    def close(self) -> None:
        self.env.close()

    def _base(self) -> Any:
        return self.env.unwrapped

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [int(indices)] if isinstance(indices, int | np.integer) else [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        values = self._base().get_attr(attr_name)
        return [values[i] for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        values = list(self._base().get_attr(attr_name))
        for i in self._indices(indices):
            values[i] = value
        self._base().set_attr(attr_name, values)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        results = self._base().call(method_name, *method_args, **method_kwargs)
        return [results[i] for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        envs: Sequence[gym.Env] | None = getattr(self._base(), "envs", None)  # SyncVectorEnv's; async: unknown
        if envs is None:
            return [False] * len(self._indices(indices))
        return [_is_wrapped(envs[i], wrapper_class) for i in self._indices(indices)]


def _is_wrapped(env: gym.Env, wrapper_class: type[gym.Wrapper]) -> bool:
    while isinstance(env, gym.Wrapper):
        if isinstance(env, wrapper_class):
            return True
        env = env.env
    return False
