"""Batched potential-based shaping for gymnasium vector envs (``SyncVectorEnv``/``AsyncVectorEnv``, CleanRL style).

:class:`PBRSVectorWrapper` is a ``gymnasium.vector.VectorWrapper`` that scores every sub-env in **one** encoder
pass per vector step. Each sub-env renders its own views inside the sub-env (:class:`~.pbrs.RenderViews`),
so the terminal frame of a finished episode is rendered before gymnasium resets it, and an ``AsyncVectorEnv``
renders in its worker processes. Both autoreset modes of gymnasium 1.x are handled, read from
``metadata["autoreset_mode"]`` as gymnasium's own vector reward wrappers do:

* ``NEXT_STEP`` (the default): a sub-env that finished at step t is reset at step t+1, which returns the new
  episode's first observation, reward 0 and no termination; the wrapper returns reward 0 there (no transition
  happened) and takes that first frame's potential as the new episode's phi(s).
* ``SAME_STEP``: the reset happens inside step t; the reached state's observation and info are in
  ``info["final_obs"]``/``info["final_info"]``, its frames in ``info["final_info"]["rdino/frames"]``.

The reward of every real transition is the one rule :func:`~.pbrs.pbrs` that the single-env and SB3 wrappers
apply, so the results equal N single-env :class:`~.pbrs.PBRSRewardWrapper` (tests, both modes, Sync and
Async). ``info`` gains the arrays ``original_env_rew``, ``rdino/potential``, ``rdino/shaping``,
``rdino/base_reward`` (with gymnasium's ``_key`` masks).

A registered id's vector env (``gym.make_vec("RewardingDINO/drawer-open-v3", num_envs=4)``, or
:func:`rewarding_dino_gym.make.make_shaped_vec`) is this wrapper; :meth:`PBRSVectorWrapper.from_env_fns` shapes
your own envs.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.core import ActType, ObsType
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv, VectorEnv, VectorWrapper

from rewarding_dino_gym.shaping.overlap import default_overlap, overlapped_step
from rewarding_dino_gym.shaping.pbrs import (
    DEFAULT_BASE_REWARD,
    DEFAULT_GAMMA,
    DEFAULT_SCALE,
    FRAMES_KEY,
    NS,
    BaseReward,
    ModelPotential,
    RenderViews,
    base_reward_value,
    check_finite,
    check_gamma,
    no_frames_error,
    pbrs,
)

SHAPING_KEYS = ("original_env_rew", f"{NS}/potential", f"{NS}/shaping", f"{NS}/base_reward")


class PBRSVectorWrapper(VectorWrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs):
    """``base + scale * (gamma * phi(s') - phi(s))`` for every sub-env of a gymnasium vector env, batched.

    Args:
        env: a vector env whose sub-envs are wrapped in ``RenderViews(env, model.config.render.nominal())``
            (:meth:`from_env_fns` builds one).
        model: the ``RewardModel``.
        prompt: the goal text.
        gamma: the learner's discount (default :data:`~rewarding_dino_gym.common.defaults.DEFAULT_GAMMA`).
        scale: multiplies the shaping term (default :data:`~rewarding_dino_gym.common.defaults.DEFAULT_SCALE`).
        base_reward: ``"success"`` (``info["success"]``), ``"env"`` or ``f(obs, reward, info)`` per sub-env.
        overlap_groups: on a gymnasium ``AsyncVectorEnv``, step the sub-envs in this many groups and encode each
            group's frames while the next one steps (:mod:`.overlap`: same transitions and rewards; slower on a
            2-core CPU, so 1 by default: one encoder pass after every sub-env stepped).

    Raises:
        ValueError: ``gamma`` is not in (0, 1], the env's autoreset mode is ``DISABLED``, or ``overlap_groups > 1``
            on an env that is not an ``AsyncVectorEnv``.

    Warns:
        OutsideTrainingWarning: ``prompt`` is not one of the model's training prompts.

    Example:
        >>> from gymnasium.vector import SyncVectorEnv
        >>> from rewarding_dino_gym import PBRSVectorWrapper, RenderViews
        >>> from rewarding_dino_gym.hub.load import load_head
        >>> from rewarding_dino_gym.make import make_sparse
        >>> model = load_head("rdino-surrogate-v2-s16d4-64m02-24task")  # a shipped head (rdino heads list)
        >>> spec = model.config.render.nominal()
        >>> envs = SyncVectorEnv([lambda: RenderViews(make_sparse("drawer-open-v3"), spec)] * 2)
        >>> envs = PBRSVectorWrapper(envs, model, "open the drawer", scale=10)
        >>> obs, info = envs.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = envs.step(envs.action_space.sample())
        >>> reward.shape, info["rdino/potential"].shape
        ((2,), (2,))
        >>> envs.close()
    """


    @classmethod
    def from_env_fns(cls, env_fns: Sequence[Callable[[], gym.Env]], model: Any, prompt: str,
                     gamma: float = DEFAULT_GAMMA, scale: float = DEFAULT_SCALE,
                     base_reward: BaseReward = DEFAULT_BASE_REWARD, vectorization: str = "sync",
                     autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP,
                     context: str | None = "spawn", overlap_groups: int | None = None) -> PBRSVectorWrapper:
        """A gymnasium ``SyncVectorEnv``/``AsyncVectorEnv`` of your own ``env_fns``, each rendering the model's
        views, shaped in one encoder pass per step (``gym.make_vec`` of a registered id builds the same).

        Args:
            env_fns: one function per sub-env, each making a MuJoCo env with the model's cameras.
            model: the ``RewardModel``.
            prompt: the goal text.
            gamma: the learner's discount.
            scale: multiplies the shaping term.
            base_reward: ``"success"``, ``"env"`` or ``f(obs, reward, info)``.
            vectorization: ``"sync"`` (``SyncVectorEnv``) or ``"async"`` (``AsyncVectorEnv``, one worker process
                per sub-env).
            autoreset_mode: gymnasium's ``NEXT_STEP`` or ``SAME_STEP``.
            context: the async workers' start method; "spawn" by default, since a forked child inherits the
                parent's EGL/MuJoCo rendering state (see :mod:`rewarding_dino_gym.rendering.renderer`).
            overlap_groups: as for the constructor (async only).

        Returns:
            The shaped vector env.

        Raises:
            ValueError: an unknown ``vectorization``, or as the constructor.

        Example:
            >>> from rewarding_dino_gym import PBRSVectorWrapper
            >>> from rewarding_dino_gym.hub.load import load_head
            >>> from rewarding_dino_gym.make import make_sparse
            >>> model = load_head("rdino-surrogate-v2-s16d4-64m02-24task")
            >>> envs = PBRSVectorWrapper.from_env_fns([lambda: make_sparse("drawer-open-v3")] * 2, model,
            ...                                       "open the drawer")
            >>> obs, info = envs.reset(seed=0)
            >>> envs.num_envs, envs.prompt
            (2, 'open the drawer')
            >>> envs.close()
        """
        spec = model.config.render.nominal()
        venv = vector_env([lambda f=f: RenderViews(f(), spec) for f in env_fns], vectorization, autoreset_mode,
                          context)
        return cls(venv, model, prompt, gamma, scale, base_reward, overlap_groups)

    def __init__(self, env: VectorEnv, model: Any, prompt: str, gamma: float = DEFAULT_GAMMA,
                 scale: float = DEFAULT_SCALE, base_reward: BaseReward = DEFAULT_BASE_REWARD,
                 overlap_groups: int | None = None) -> None:
        gym.utils.RecordConstructorArgs.__init__(self, model=model, prompt=prompt, gamma=gamma, scale=scale,
                                                 base_reward=base_reward, overlap_groups=overlap_groups)
        VectorWrapper.__init__(self, env)
        self.potential = ModelPotential(model, prompt)
        self.gamma, self.scale, self.base_reward = check_gamma(gamma), float(scale), base_reward
        self.autoreset_mode = self.env.metadata.get("autoreset_mode", AutoresetMode.NEXT_STEP)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode {self.autoreset_mode} is not supported: use NEXT_STEP or SAME_STEP "
                             "(with DISABLED the wrapper cannot see where episodes restart)")
        self._phi = np.zeros(self.num_envs, np.float64)
        self._autoreset = np.zeros(self.num_envs, bool)  # NEXT_STEP: sub-envs whose next step is a reset
        self.overlap_groups = default_overlap(self.env, overlap_groups)

    @property
    def prompt(self) -> str:
        """The current goal text."""
        return self.potential.prompt

    def reset(self, *, seed: int | list[int] | None = None,
              options: dict[str, Any] | None = None) -> tuple[ObsType, dict[str, Any]]:
        """Reset every sub-env and compute phi of their first states (one encoder pass).

        Args:
            seed: passed to the vector env's ``reset`` (one seed, or one per sub-env).
            options: passed to the vector env's ``reset``.

        Returns:
            The vector env's ``(obs, info)``.

        Raises:
            RuntimeError: a sub-env's info carries no rendered frames (not wrapped in ``RenderViews``).
            ValueError: a potential is not finite.
        """
        obs, info = self.env.reset(seed=seed, options=options)
        self._phi = check_finite(self.potential.from_frames(_frames(info, range(self.num_envs), "reset")), "reset")
        self._autoreset[:] = False
        return obs, info

    def step(self, actions: ActType) -> tuple[ObsType, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        """Step every sub-env and shape their rewards, all the reached states in one encoder pass.

        Args:
            actions: one action per sub-env.

        Returns:
            ``(obs, rewards, terminated, truncated, info)``: ``rewards`` float64 ``(num_envs,)``, 0 for a
            ``NEXT_STEP`` reset step; ``info`` with the shaping keys (above).

        Raises:
            RuntimeError: a sub-env's info carries no rendered frames.
            ValueError: a potential is not finite.
        """
        (obs, env_rewards, terminated, truncated, info), tokens = self._step_and_encode(actions)
        n, done = self.num_envs, np.logical_or(terminated, truncated)
        everyone = range(n)
        phis = check_finite(self.potential.score(tokens), "step")
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            ended = np.flatnonzero(done)  # tokens: the reached states of the ended sub-envs, then every sub-env's
            reached = phis[len(ended):].copy()
            reached[ended] = phis[: len(ended)]
            restart = phis[len(ended):][ended]
        else:
            reached = phis
            ended = np.flatnonzero(self._autoreset)  # these steps were resets: their frame starts an episode
        real = ~self._autoreset if self.autoreset_mode == AutoresetMode.NEXT_STEP else np.ones(n, bool)
        base = np.array([base_reward_value(self.base_reward, *self._reached(obs, env_rewards, info, i, done[i]))
                         if real[i] else 0.0 for i in everyone])
        rewards, shaping, phi_next = pbrs(self._phi, reached, terminated, base, self.gamma, self.scale)
        rewards, shaping = np.where(real, rewards, 0.0), np.where(real, shaping, 0.0)
        _record(info, env_rewards, np.where(real, phi_next, reached), shaping, base, self.prompt)
        self._phi = phi_next
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            self._phi[ended] = restart
        else:
            self._phi[ended] = reached[ended]  # phi(s0) of the new episode
            self._autoreset = done.copy()
        return obs, rewards.astype(np.float64), terminated, truncated, info

    def _step_and_encode(self, actions: ActType) -> tuple[tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict],
                                                          torch.Tensor]:
        """The vector step and the tokens of the states it reached (SAME_STEP: ended sub-envs' reached states
        first, then every sub-env's current one), overlapped with the workers where the env allows it."""
        same_step = self.autoreset_mode == AutoresetMode.SAME_STEP
        if self.overlap_groups > 1:
            step, current, final = overlapped_step(self.env, actions, self.potential.encode, self.overlap_groups)
            ended = np.flatnonzero(np.logical_or(step[2], step[3])) if same_step else []
            missing = [int(i) for i in ended if int(i) not in final]
            if missing:
                raise no_frames_error("final", missing)
            return step, torch.cat([final[int(i)] for i in ended] + [current], dim=0)
        step = self.env.step(actions)
        info, everyone = step[4], range(self.num_envs)
        frames = _frames(info, everyone, "step")
        if same_step:
            frames = _frames(info.get("final_info", {}), np.flatnonzero(np.logical_or(step[2], step[3])),
                             "final") + frames
        return step, self.potential.encode(frames)

    def set_prompt(self, prompt: str) -> None:
        """New goal for all sub-envs; the current potentials are recomputed from cached tokens (head pass).

        Args:
            prompt: the new goal text.

        Raises:
            RuntimeError: called before ``reset``.
            ValueError: ``prompt`` is empty.
        """
        if prompt != self.potential.prompt:
            self.potential.set_prompt(prompt)
            rescored = self.potential.rescore_cached()
            self._phi = rescored[-self.num_envs:].astype(np.float64)  # the last num_envs rows: current states

    def _reached(self, obs: Any, env_rewards: np.ndarray, info: dict, i: int, done: bool) -> tuple[Any, float, dict]:
        """(obs, env reward, info) of the state sub-env i's step reached (SAME_STEP: from final_obs/final_info)."""
        if self.autoreset_mode == AutoresetMode.SAME_STEP and done:
            return info["final_obs"][i], float(env_rewards[i]), env_info(info["final_info"], i)
        return sub_obs(obs, i), float(env_rewards[i]), env_info(info, i)


def _frames(info: dict, envs: Sequence[int] | np.ndarray, where: str) -> list[list[np.ndarray]]:
    arr, mask = info.get(FRAMES_KEY), info.get(f"_{FRAMES_KEY}")
    missing = [int(i) for i in envs if arr is None or mask is None or not mask[i]]
    if missing:
        raise no_frames_error(where, missing)
    return [arr[i] for i in envs]


def env_info(info: dict, i: int) -> dict[str, Any]:
    """Sub-env i's own info dict out of gymnasium's batched one (keys its mask marks present).

    Args:
        info: a vector env's batched info (nested dicts are split too; the frames are left out).
        i: the sub-env.

    Returns:
        Sub-env i's info.

    Example:
        >>> import numpy as np
        >>> env_info({"success": np.array([0.0, 1.0]), "_success": np.array([True, True])}, 1)
        {'success': np.float64(1.0)}
    """
    out = {}
    for key, value in info.items():
        if key.startswith("_") or key == FRAMES_KEY:
            continue
        mask = info.get(f"_{key}")
        if mask is not None and mask[i]:
            out[key] = env_info(value, i) if isinstance(value, dict) else value[i]
    return out


def sub_obs(obs: Any, i: int) -> Any:
    """Sub-env i's observation out of a batched one (an array, or dicts and tuples of them).

    Args:
        obs: the batched observation.
        i: the sub-env.

    Returns:
        Sub-env i's observation, of the same structure.
    """
    if isinstance(obs, dict):
        return {k: sub_obs(v, i) for k, v in obs.items()}
    if isinstance(obs, tuple):
        return tuple(sub_obs(v, i) for v in obs)
    return obs[i]


def _record(info: dict, env_rewards: np.ndarray, potential: np.ndarray, shaping: np.ndarray, base: np.ndarray,
            prompt: str) -> None:
    """The shaping info keys every wrapper adds, as gymnasium's batched arrays with all-True masks."""
    info.pop(FRAMES_KEY, None)
    info.pop(f"_{FRAMES_KEY}", None)
    if isinstance(info.get("final_info"), dict):
        info["final_info"].pop(FRAMES_KEY, None)
        info["final_info"].pop(f"_{FRAMES_KEY}", None)
    n = len(env_rewards)
    for key, value in zip(SHAPING_KEYS, (env_rewards, potential, shaping, base)):
        info[key] = np.asarray(value, np.float64)
        info[f"_{key}"] = np.ones(n, bool)
    info[f"{NS}/prompt"] = np.full(n, prompt, dtype=object)
    info[f"_{NS}/prompt"] = np.ones(n, bool)


def vector_env(env_fns: Sequence[Callable[[], gym.Env]], vectorization: str = "sync",
               autoreset_mode: AutoresetMode = AutoresetMode.NEXT_STEP, context: str | None = "spawn") -> VectorEnv:
    """gymnasium's ``SyncVectorEnv`` (``"sync"``) or ``AsyncVectorEnv`` (``"async"``) of ``env_fns``.

    Args:
        env_fns: one function per sub-env.
        vectorization: ``"sync"`` or ``"async"``.
        autoreset_mode: gymnasium's autoreset mode.
        context: the async workers' start method.

    Returns:
        The vector env.

    Raises:
        ValueError: an unknown ``vectorization``.
    """
    if vectorization not in ("sync", "async"):
        raise ValueError(f"vectorization must be 'sync' or 'async', got {vectorization!r}")
    if vectorization == "sync":
        return SyncVectorEnv(env_fns, autoreset_mode=autoreset_mode)
    return AsyncVectorEnv(env_fns, autoreset_mode=autoreset_mode, context=context)
