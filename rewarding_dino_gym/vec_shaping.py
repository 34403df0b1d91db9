"""Batched potential-based shaping for SB3 vector envs: one encoder pass per VecEnv step for all sub-envs.

SB3 VecEnvs reset a finished sub-env inside ``step``, before a VecEnvWrapper sees it. So each sub-env renders
its own views in :class:`RenderViews` (a gymnasium wrapper *inside* the sub-env) right after every step and
reset: the terminal frame travels in the step's ``info`` and the new episode's first frame in
``venv.reset_infos``. :class:`PBRSVecEnvWrapper` then scores all those frames in one encoder pass.

Gymnasium's own vector envs (``SyncVectorEnv``/``AsyncVectorEnv``, CleanRL-style code) have their batched
wrapper in :mod:`rewarding_dino_gym.vector`; all of them apply the one shaping rule, :func:`~.shaping.pbrs`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from stable_baselines3.common.vec_env import DummyVecEnv, VecEnv, VecEnvWrapper

from .shaping import (  # noqa: F401  (RenderViews, FRAMES_KEY: re-exported, their historical home)
    DEFAULT_BASE_REWARD,
    DEFAULT_GAMMA,
    DEFAULT_SCALE,
    FRAMES_KEY,
    ModelPotential,
    RenderViews,
    base_reward_value,
    check_finite,
    check_gamma,
    pbrs,
    record_shaping,
)


class PBRSVecEnvWrapper(VecEnvWrapper):
    """SB3 VecEnvWrapper: ``base + scale * (gamma * phi(s') - phi(s))`` for every sub-env, batched.

    The sub-envs must be wrapped in :class:`RenderViews` with the model's render spec (use
    :func:`make_shaped_vec_env`). Same semantics as ``PBRSRewardWrapper``: phi of a truly terminal state is 0,
    on truncation (``info["TimeLimit.truncated"]``) the real terminal frame's potential is used.

    Example:
        >>> venv = make_shaped_vec_env(lambda: gym.make(...), 8, model, "open the drawer")  # doctest: +SKIP
        >>> obs = venv.reset()  # doctest: +SKIP
    """

    def __init__(self, venv: VecEnv, model: Any, prompt: str, gamma: float = DEFAULT_GAMMA,
                 scale: float = DEFAULT_SCALE, base_reward: Any = DEFAULT_BASE_REWARD) -> None:
        super().__init__(venv)
        self.potential = ModelPotential(model, prompt)
        self.gamma, self.scale, self.base_reward = check_gamma(gamma), float(scale), base_reward
        self._phi = np.zeros(self.num_envs, np.float64)
        self._current = np.arange(self.num_envs)  # rows of the cached tokens holding each env's current state

    def set_prompt(self, prompt: str) -> None:
        """New goal for all sub-envs; their current potentials are recomputed from cached tokens (head pass)."""
        if prompt != self.potential.prompt:
            self.potential.set_prompt(prompt)
            self._phi = self.potential.rescore_cached()[self._current].astype(np.float64)

    def _frames(self, infos: list[dict] | tuple, where: str) -> list[list[np.ndarray]]:
        try:
            return [info.pop(FRAMES_KEY) for info in infos]
        except KeyError as e:
            raise RuntimeError(f"no rendered frames in the sub-envs' {where} infos: wrap each sub-env in "
                               "RenderViews(env, model.config.render) (make_shaped_vec_env does)") from e

    def reset(self) -> Any:
        obs = self.venv.reset()
        self._phi = check_finite(self.potential.from_frames(self._frames(self.venv.reset_infos, "reset")), "reset")
        self._current = np.arange(self.num_envs)
        return obs

    def step_wait(self) -> tuple[Any, np.ndarray, np.ndarray, list[dict]]:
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


def make_shaped_vec_env(env_fn: Callable[[], gym.Env] | list[Callable[[], gym.Env]], n_envs: int, model: Any,
                        prompt: str, gamma: float = DEFAULT_GAMMA, scale: float = DEFAULT_SCALE,
                        base_reward: Any = DEFAULT_BASE_REWARD, vec_env_cls: type[VecEnv] = DummyVecEnv,
                        seed: int | None = None, monitor: bool = True) -> VecEnv:
    """``n_envs`` copies of ``env_fn`` (or the given list), each rendering the model's views, shaped in batch.

    ``seed``: sub-env i's first reset gets ``seed + i`` (SB3's ``VecEnv.seed``; Meta-World envs from
    :func:`~.envs.make_task_env` follow it). ``monitor``: wrap the result in SB3's ``VecMonitor``, so the episode
    returns SB3 logs (``ep_rew_mean``) are of the shaped reward the agent learns from, as ``make_vec_env``'s
    ``Monitor`` would; attribute access (``set_prompt``, ``potential``) reaches the :class:`PBRSVecEnvWrapper`.
    """
    from stable_baselines3.common.vec_env import VecMonitor

    fns = env_fn if isinstance(env_fn, list) else [env_fn] * n_envs
    nominal = model.config.render.nominal()
    venv = vec_env_cls([(lambda f=f: RenderViews(f(), nominal)) for f in fns])
    if seed is not None:
        venv.seed(seed)
    shaped = PBRSVecEnvWrapper(venv, model, prompt, gamma, scale, base_reward)
    return VecMonitor(shaped) if monitor else shaped
