"""Batched potential-based shaping for SB3 vector envs: one encoder pass per VecEnv step for all sub-envs.

SB3 VecEnvs reset a finished sub-env inside ``step``, before a VecEnvWrapper sees it. So each sub-env renders
its own views in :class:`RenderViews` (a gymnasium wrapper *inside* the sub-env) right after every step and
reset: the terminal frame travels in the step's ``info`` and the new episode's first frame in
``venv.reset_infos``. :class:`PBRSVecEnvWrapper` then scores all those frames in one encoder pass.

Gymnasium's own vector envs (``SyncVectorEnv``/``AsyncVectorEnv``, CleanRL-style code) have their batched
wrapper in :mod:`rewarding_dino_gym.shaping.gym_vector`; all of them apply the one shaping rule, :func:`~.pbrs.pbrs`.

:class:`SB3VecEnv` is the other direction: SB3 training on a gymnasium ``VectorEnv`` (``gym.make_vec`` of a
registered id, built with ``autoreset_mode=SAME_STEP``, SB3's semantics: a finished sub-env is reset inside
``step``, its last observation in ``info["terminal_observation"]``).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper, VecMonitor
from stable_baselines3.common.vec_env.base_vec_env import VecEnvIndices, VecEnvStepReturn

from rewarding_dino_gym.shaping.gym_vector import SHAPING_KEYS, env_info, sub_obs
from rewarding_dino_gym.shaping.pbrs import (  # noqa: F401  (RenderViews, FRAMES_KEY: re-exported, their historical home)
    DEFAULT_BASE_REWARD,
    DEFAULT_GAMMA,
    DEFAULT_SCALE,
    FRAMES_KEY,
    NS,
    ModelPotential,
    RenderViews,
    base_reward_value,
    check_finite,
    check_gamma,
    no_frames_error,
    pbrs,
    record_shaping,
)


class PBRSVecEnvWrapper(VecEnvWrapper):
    """SB3 VecEnvWrapper: ``base + scale * (gamma * phi(s') - phi(s))`` for every sub-env, batched.

    The sub-envs must be wrapped in :class:`~.pbrs.RenderViews` with the model's render spec (:meth:`from_env_fns`
    does it). Same semantics as :class:`~.pbrs.PBRSRewardWrapper`: phi of a truly terminal state is 0, on
    truncation (``info["TimeLimit.truncated"]``) the real terminal frame's potential is used. Each step's
    ``infos[i]`` gains ``original_env_rew``, ``rdino/potential``, ``rdino/shaping``, ``rdino/base_reward`` and
    ``rdino/prompt``.

    Args:
        venv: an SB3 ``VecEnv`` whose sub-envs render the model's views (``RenderViews``).
        model: the ``RewardModel``.
        prompt: the goal text.
        gamma: the learner's discount.
        scale: multiplies the shaping term.
        base_reward: ``"success"``, ``"env"`` or ``f(obs, reward, info)`` per sub-env.

    Raises:
        ValueError: ``gamma`` is not in (0, 1].

    Warns:
        OutsideTrainingWarning: ``prompt`` is not one of the model's training prompts.

    Example:
        >>> from stable_baselines3.common.vec_env import DummyVecEnv
        >>> from rewarding_dino_gym import PBRSVecEnvWrapper, RenderViews
        >>> from rewarding_dino_gym.hub.load import load_head
        >>> from rewarding_dino_gym.make import make_sparse
        >>> model = load_head("rdino-surrogate-v2-s16d4-64m02-24task")  # a shipped head (rdino heads list)
        >>> spec = model.config.render.nominal()
        >>> venv = DummyVecEnv([lambda: RenderViews(make_sparse("drawer-open-v3"), spec)] * 2)
        >>> venv = PBRSVecEnvWrapper(venv, model, "open the drawer")
        >>> obs = venv.reset()
        >>> obs, rewards, dones, infos = venv.step([venv.action_space.sample() for _ in range(2)])
        >>> rewards.shape, sorted(k for k in infos[0] if k.startswith("rdino/"))
        ((2,), ['rdino/base_reward', 'rdino/potential', 'rdino/prompt', 'rdino/shaping'])
        >>> venv.close()
    """


    @classmethod
    def from_env_fns(cls, env_fn: Callable[[], gym.Env] | list[Callable[[], gym.Env]], n_envs: int, model: Any,
                     prompt: str, gamma: float = DEFAULT_GAMMA, scale: float = DEFAULT_SCALE,
                     base_reward: Any = DEFAULT_BASE_REWARD, vec_env_cls: type[VecEnv] = DummyVecEnv,
                     seed: int | None = None, monitor: bool = True) -> VecEnv:
        """``n_envs`` copies of ``env_fn`` (or the given list: your own envs), each rendering the model's views,
        shaped in batch.

        Args:
            env_fn: makes one sub-env (a MuJoCo env with the model's cameras), or a list of such functions.
            n_envs: how many copies of ``env_fn`` (ignored for a list).
            model: the ``RewardModel``.
            prompt: the goal text.
            gamma: the learner's discount.
            scale: multiplies the shaping term.
            base_reward: ``"success"``, ``"env"`` or ``f(obs, reward, info)``.
            vec_env_cls: SB3's ``DummyVecEnv`` (default) or ``SubprocVecEnv``.
            seed: sub-env i's first reset gets ``seed + i`` (SB3's ``VecEnv.seed``; Meta-World envs from
                :func:`~rewarding_dino_gym.tasks.factory.make_task_env` follow it).
            monitor: wrap the result in SB3's ``VecMonitor``, so the episode returns SB3 logs (``ep_rew_mean``)
                are of the shaped reward the agent learns from, as ``make_vec_env``'s ``Monitor`` would; attribute
                access (``set_prompt``, ``potential``) reaches the :class:`PBRSVecEnvWrapper`.

        Returns:
            The shaped ``VecEnv`` (a ``VecMonitor`` of it with ``monitor``).

        Example:
            >>> from stable_baselines3 import PPO
            >>> from rewarding_dino_gym import PBRSVecEnvWrapper
            >>> from rewarding_dino_gym.hub.load import load_head
            >>> from rewarding_dino_gym.make import make_sparse
            >>> model = load_head("rdino-surrogate-v2-s16d4-64m02-24task")
            >>> venv = PBRSVecEnvWrapper.from_env_fns(lambda: make_sparse("drawer-open-v3"), 2, model,
            ...                                       "open the drawer", seed=0)
            >>> _ = PPO("MlpPolicy", venv, n_steps=8, batch_size=16, seed=0).learn(16)
            >>> venv.close()
        """
        fns = env_fn if isinstance(env_fn, list) else [env_fn] * n_envs
        nominal = model.config.render.nominal()
        venv = vec_env_cls([(lambda f=f: RenderViews(f(), nominal)) for f in fns])
        if seed is not None:
            venv.seed(seed)
        shaped = cls(venv, model, prompt, gamma, scale, base_reward)
        return VecMonitor(shaped) if monitor else shaped

    def __init__(self, venv: VecEnv, model: Any, prompt: str, gamma: float = DEFAULT_GAMMA,
                 scale: float = DEFAULT_SCALE, base_reward: Any = DEFAULT_BASE_REWARD) -> None:
        super().__init__(venv)
        self.potential = ModelPotential(model, prompt)
        self.gamma, self.scale, self.base_reward = check_gamma(gamma), float(scale), base_reward
        self._phi = np.zeros(self.num_envs, np.float64)
        self._current = np.arange(self.num_envs)  # rows of the cached tokens holding each env's current state

    def set_prompt(self, prompt: str) -> None:
        """New goal for all sub-envs; their current potentials are recomputed from cached tokens (head pass).

        Args:
            prompt: the new goal text.

        Raises:
            RuntimeError: called before ``reset``.
            ValueError: ``prompt`` is empty.
        """
        if prompt != self.potential.prompt:
            self.potential.set_prompt(prompt)
            self._phi = self.potential.rescore_cached()[self._current].astype(np.float64)

    def _frames(self, infos: list[dict] | tuple, where: str) -> list[list[np.ndarray]]:
        try:
            return [info.pop(FRAMES_KEY) for info in infos]
        except KeyError as e:
            raise no_frames_error(where) from e

    def reset(self) -> Any:
        """Reset every sub-env and compute phi of their first states (one encoder pass).

        Returns:
            The ``VecEnv``'s batched observation.

        Raises:
            RuntimeError: a sub-env's reset info carries no rendered frames (not wrapped in ``RenderViews``).
            ValueError: a potential is not finite.
        """
        obs = self.venv.reset()
        self._phi = check_finite(self.potential.from_frames(self._frames(self.venv.reset_infos, "reset")), "reset")
        self._current = np.arange(self.num_envs)
        return obs

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict]]:
        """The step's results with shaped rewards: the reached states and the new episodes' first states of the
        sub-envs SB3 reset, all in one encoder pass.

        Returns:
            ``(obs, rewards, dones, infos)``: ``rewards`` float32 ``(num_envs,)``.

        Raises:
            RuntimeError: a sub-env's info carries no rendered frames.
            ValueError: a potential is not finite.
        """
        obs, env_rewards, dones, infos = self.venv.step_wait()
        n = self.num_envs
        done_idx = np.flatnonzero(dones)
        frames = self._frames(infos, "step") + self._frames([self.venv.reset_infos[i] for i in done_idx], "reset")
        phis = check_finite(self.potential.from_frames(frames), "step")  # one encoder pass for all of them
        truncated = np.array([bool(info.get("TimeLimit.truncated", False)) for info in infos])
        base = np.array([base_reward_value(self.base_reward, _step_obs(obs, i, dones[i], info), float(env_rewards[i]),
                                           info) for i, info in enumerate(infos)])
        rewards, shaping, phi_next = pbrs(self._phi, phis[:n], dones & ~truncated, base, self.gamma, self.scale)
        for i, info in enumerate(infos):
            record_shaping(info, env_rewards[i], phi_next[i], shaping[i], base[i], self.potential.prompt)
        self._phi = phi_next.copy()
        self._current = np.arange(n)
        self._phi[done_idx] = phis[n:]
        self._current[done_idx] = n + np.arange(len(done_idx))
        return obs, rewards.astype(np.float32), dones, infos


def _step_obs(obs: Any, i: int, done: bool, info: dict) -> Any:
    """Sub-env i's observation of the state its step reached: SB3 has already reset a finished sub-env, whose
    reached state is ``info["terminal_observation"]``."""
    if done and "terminal_observation" in info:
        return info["terminal_observation"]
    if isinstance(obs, dict):
        return {k: v[i] for k, v in obs.items()}
    return obs[i]


STEP_KEYS = (*SHAPING_KEYS, f"{NS}/prompt")  # what a shaping vector wrapper records about the step itself


class SB3VecEnv(VecEnv):
    """An SB3 ``VecEnv`` over a gymnasium ``VectorEnv`` whose autoreset mode is ``SAME_STEP``.

    Seeding follows SB3: ``seed(s)`` (PPO's ``seed=`` calls it) makes the next ``reset`` pass ``s + i`` to sub-env
    i. Each step's ``infos[i]`` is sub-env i's info of the state it reached (for a finished sub-env, gymnasium's
    ``final_info``), with ``terminal_observation`` and ``TimeLimit.truncated`` where SB3 expects them; the new
    episode's reset info goes to ``reset_infos[i]``.

    Args:
        env: a gymnasium vector env with ``autoreset_mode=SAME_STEP``.

    Raises:
        ValueError: the env's autoreset mode is not ``SAME_STEP``.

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
        """Reset every sub-env, with the seeds and options ``seed``/``set_options`` gave (then cleared).

        Returns:
            The batched observation; the sub-envs' reset infos go to ``reset_infos``.
        """
        seeds = None if all(s is None for s in self._seeds) else list(self._seeds)
        options = self._options[0] if self._options and all(o == self._options[0] for o in self._options) else {}
        obs, info = self.env.reset(seed=seeds, options=options or None)
        self._reset_seeds()
        self._reset_options()
        self.reset_infos = [env_info(info, i) for i in range(self.num_envs)]
        return obs

    def step_async(self, actions: np.ndarray) -> None:
        """Keep the actions for :meth:`step_wait`.

        Args:
            actions: one action per sub-env.
        """
        self._actions = actions

    def step_wait(self) -> VecEnvStepReturn:
        """Step the vector env with the actions of :meth:`step_async`.

        Returns:
            ``(obs, rewards, dones, infos)`` as SB3 expects them (above).

        Raises:
            RuntimeError: no ``step_async`` came first.
        """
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
        """Close the vector env."""
        self.env.close()

    def _base(self) -> Any:
        return self.env.unwrapped

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        if indices is None:
            return list(range(self.num_envs))
        return [int(indices)] if isinstance(indices, int | np.integer) else [int(i) for i in indices]

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        """An attribute of the sub-envs (gymnasium's ``VectorEnv.get_attr``).

        Args:
            attr_name: the attribute.
            indices: the sub-envs (an index or several); None: all.

        Returns:
            Its value in each sub-env asked for.
        """
        values = self._base().get_attr(attr_name)
        return [values[i] for i in self._indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        """Set an attribute of the sub-envs (gymnasium's ``VectorEnv.set_attr``).

        Args:
            attr_name: the attribute.
            value: its new value.
            indices: the sub-envs; None: all.
        """
        values = list(self._base().get_attr(attr_name))
        for i in self._indices(indices):
            values[i] = value
        self._base().set_attr(attr_name, values)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None,
                   **method_kwargs: Any) -> list[Any]:
        """Call a method of every sub-env (gymnasium's ``VectorEnv.call``).

        Args:
            method_name: the method.
            *method_args: its positional arguments.
            indices: the sub-envs whose results to return; None: all (every sub-env is called).
            **method_kwargs: its keyword arguments.

        Returns:
            The results of the sub-envs asked for.
        """
        results = self._base().call(method_name, *method_args, **method_kwargs)
        return [results[i] for i in self._indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        """Whether each sub-env is wrapped in ``wrapper_class``.

        Args:
            wrapper_class: the gymnasium wrapper class.
            indices: the sub-envs; None: all.

        Returns:
            One flag per sub-env asked for (all False for an ``AsyncVectorEnv``, whose sub-envs live in workers).
        """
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
