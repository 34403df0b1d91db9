"""Potential-based reward shaping (Ng et al. 1999) with a learned image reward as the potential.

``PBRSRewardWrapper`` returns ``base + scale * (gamma * phi(s') - phi(s))``. The base reward is Meta-World's
binary success by default (as in the paper). With phi a function of state this keeps the optimal policy; a
learned phi sees only images, a partial observation, so the guarantee holds only as far as the cameras show
the task-relevant state (docs/concepts/pbrs.md).

The potentials (:mod:`~rewarding_dino_gym.shaping.potentials`: a learned head's, the analytic oracle, any
callable) and the render-into-info wrapper of the batched paths (:mod:`~rewarding_dino_gym.shaping.views`) have
modules of their own; their names are importable from here too.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.core import ActType, ObsType

# The one set of shaping defaults (gamma, scale, base reward) lives in .defaults; re-exported here.
from rewarding_dino_gym.common.defaults import DEFAULT_BASE_REWARD, DEFAULT_GAMMA, DEFAULT_SCALE, BaseReward  # noqa: F401
from rewarding_dino_gym.common.warning_types import OutsideTrainingWarning  # noqa: F401  (re-exported)
from rewarding_dino_gym.shaping.potentials import (  # noqa: F401  (re-exported: the wrappers' potentials)
    AnalyticPotential,
    ModelPotential,
    make_potential,
    warn_outside_training,
)
from rewarding_dino_gym.shaping.views import FRAMES_KEY, NS, RenderViews, no_frames_error  # noqa: F401  (re-exported)


def check_gamma(gamma: float) -> float:
    """The learner's discount, validated: shaping is potential-based only with the learner's own gamma.

    Args:
        gamma: the discount.

    Returns:
        ``gamma`` as a float.

    Raises:
        ValueError: ``gamma`` is not in (0, 1].
    """
    if not 0.0 < float(gamma) <= 1.0:
        raise ValueError(f"gamma must be in (0, 1] (the learner's discount, SB3 PPO: {DEFAULT_GAMMA}), got {gamma}")
    return float(gamma)


def check_finite(phi: Any, where: str) -> np.ndarray:
    """Potentials as float64, refusing NaN/inf: a broken model or callable must not reach the learner as a reward.

    Args:
        phi: a potential or an array of them (one per sub-env).
        where: what they are of (``"reset"``, ``"s'"``), for the error.

    Returns:
        ``phi`` as a float64 array.

    Raises:
        ValueError: a value is NaN or infinite (the message names the sub-envs).
    """
    arr = np.asarray(phi, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(arr.reshape(-1)))
    if len(bad):
        raise ValueError(f"the potential is not finite ({arr.reshape(-1)[bad].tolist()}) at {where}"
                         f"{'' if arr.ndim == 0 else f' for sub-env(s) {bad.tolist()}'}; the reward model or "
                         "potential callable returned it: check its inputs, or the model with rdino evaluate")
    return arr


def pbrs(phi: Any, phi_next: Any, terminated: Any, base: Any, gamma: float,
         scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The one shaping rule every wrapper applies (scalars or one value per sub-env): ``(reward, shaping, phi')``.

    ``reward = base + scale * (gamma * phi' - phi)`` with ``phi' = 0`` at a true terminal state: a terminal state
    has no future, or the agent could be paid for ending episodes. On truncation the episode is cut, not finished:
    the learner bootstraps from s', so ``phi(s')`` stays real.

    Args:
        phi: phi(s), a scalar or one per sub-env.
        phi_next: phi(s'), the same shape (ignored where ``terminated``).
        terminated: whether s' is a true terminal state.
        base: the base reward of the transition.
        gamma: the learner's discount.
        scale: multiplies the shaping term.

    Returns:
        ``(reward, shaping, phi')`` as float64 arrays: ``phi'`` is 0 where ``terminated``.

    Raises:
        ValueError: ``phi`` or a non-terminal ``phi_next`` is not finite.

    Example:
        >>> reward, shaping, phi_next = pbrs(0.2, 0.5, False, 0.0, gamma=0.99, scale=10)
        >>> round(float(reward), 3), round(float(shaping), 3), float(phi_next)
        (2.95, 2.95, 0.5)
        >>> pbrs([0.2, 0.2], [0.5, 0.5], [False, True], [0.0, 1.0], 0.99, 10)[0].round(3).tolist()
        [2.95, -1.0]
    """
    phi_next = np.where(np.asarray(terminated, bool), 0.0, check_finite(phi_next, "s'"))
    shaping = float(scale) * (float(gamma) * phi_next - check_finite(phi, "s"))
    return np.asarray(base, np.float64) + shaping, shaping, phi_next


def record_shaping(info: dict, env_reward: float, potential: float, shaping: float, base: float,
                   prompt: str | None) -> None:
    """The info keys every shaping wrapper adds (single-env and vectorised alike), written into ``info``.

    Args:
        info: one env's step info.
        env_reward: the env's own reward (``original_env_rew``).
        potential: phi(s') (``rdino/potential``).
        shaping: the shaping term (``rdino/shaping``).
        base: the base reward (``rdino/base_reward``).
        prompt: the goal text (``rdino/prompt``), None without a model potential.
    """
    info["original_env_rew"] = float(env_reward)
    info[f"{NS}/potential"] = float(potential)
    info[f"{NS}/shaping"] = float(shaping)
    info[f"{NS}/base_reward"] = float(base)
    info[f"{NS}/prompt"] = prompt


def base_reward_value(kind: BaseReward, obs: Any, env_reward: float, info: dict) -> float:
    """The base reward of one transition, the part shaping adds to.

    Args:
        kind: ``"success"`` (``info["success"]``), ``"env"`` (the env's reward) or ``f(obs, env_reward, info)``.
        obs: the reached state's observation.
        env_reward: the env's own reward.
        info: the step's info.

    Returns:
        The base reward.

    Raises:
        KeyError: ``"success"`` and ``info`` has no ``success``.
        ValueError: an unknown ``kind``.
    """
    if callable(kind):
        return float(kind(obs, env_reward, info))
    if kind == "success":
        if "success" not in info:
            raise KeyError("base_reward='success' needs info['success'] (Meta-World sets it); pass "
                           "base_reward='env' or a callable for other envs")
        return float(info["success"])
    if kind == "env":
        return float(env_reward)
    raise ValueError(f"unknown base_reward {kind!r}; use 'success', 'env' or a callable (obs, reward, info)")


class Shared:
    """A constructor argument recorded by reference in ``env.spec`` (a reward model, a potential object).

    gymnasium deep-copies a wrapper's recorded arguments into every ``env.spec`` and, on ``env.spec.make()``,
    compares them with the remade env's: a deep-copied model is another object, never equal, so remaking failed,
    and copying a model per spec is waste. ``Shared`` copies as itself and compares by identity of what it holds.

    Args:
        obj: the argument.
    """

    def __init__(self, obj: Any) -> None:
        self.obj = obj

    def __deepcopy__(self, memo: dict) -> Shared:
        return self

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Shared) and other.obj is self.obj

    def __hash__(self) -> int:
        return id(self.obj)

    def __repr__(self) -> str:
        return f"Shared({type(self.obj).__name__})"


class PBRSRewardWrapper(gym.Wrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs):
    """Shape an env's reward with a potential: ``base + scale * (gamma * phi(s') - phi(s))``.

    Args:
        env: a MuJoCo gymnasium env (for ``ModelPotential``) or any env (callable potential).
        potential: a ``RewardModel`` (with ``prompt``), ``"analytic"``, a potential object or a callable
            ``phi(env, obs, info) -> float``.
        prompt: goal text for a model potential; change it with ``set_prompt`` or ``prompt_schedule``.
        gamma: the learner's discount (SB3 PPO: 0.99). Shaping is only potential-based with the same gamma.
        scale: multiplies the shaping term (default :data:`DEFAULT_SCALE`, 10: the measured scale at which PPO
            solved window-close-v3; both potentials are ~[0, 1] and the base success reward is 1).
        base_reward: ``"success"`` (default, Meta-World's binary success), ``"env"`` or ``f(obs, r, info)``.
        prompt_schedule: ``f(step, info) -> prompt`` called after every step; chains reward functions.

    Raises:
        ValueError: ``gamma`` is not in (0, 1], no or an unknown potential, or a model potential without a prompt
            or with cameras the env lacks.
        TypeError: ``potential`` is not a model, ``"analytic"`` or a callable, or a model potential's env is not a
            MuJoCo env.

    Warns:
        OutsideTrainingWarning: a model potential's prompt is not one of its training prompts.

    ``info`` keeps the env's reward under ``original_env_rew`` and ``success``, and adds ``rdino/potential``,
    ``rdino/shaping``, ``rdino/base_reward`` and ``rdino/prompt``.

    Example:
        >>> import gymnasium as gym, numpy as np
        >>> env = gym.make("CartPole-v1")
        >>> env = PBRSRewardWrapper(env, potential=lambda e, obs, info: -abs(float(obs[2])), base_reward="env")
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(0)
        >>> sorted(k for k in info if k.startswith("rdino/"))
        ['rdino/base_reward', 'rdino/potential', 'rdino/prompt', 'rdino/shaping']
    """

    def __init__(self, env: gym.Env, potential: Any = None, prompt: str | None = None, gamma: float = DEFAULT_GAMMA,
                 scale: float = DEFAULT_SCALE, base_reward: BaseReward = DEFAULT_BASE_REWARD,
                 prompt_schedule: Callable[[int, dict], str] | None = None) -> None:
        potential = potential.obj if isinstance(potential, Shared) else potential
        gym.utils.RecordConstructorArgs.__init__(self, potential=Shared(potential), prompt=prompt, gamma=gamma,
                                                 scale=scale, base_reward=base_reward, prompt_schedule=prompt_schedule)
        gym.Wrapper.__init__(self, env)
        self.gamma = check_gamma(gamma)
        self.potential = make_potential(potential, prompt)
        if isinstance(self.potential, ModelPotential):
            self.potential.check_env(env)
        self.scale, self.base_reward = float(scale), base_reward
        self.prompt_schedule = prompt_schedule
        self._phi: float | None = None
        self._t = 0

    @property
    def prompt(self) -> str | None:
        """The current goal text; None for a potential that takes none."""
        return getattr(self.potential, "prompt", None)

    def set_prompt(self, prompt: str) -> None:
        """Switch goals mid-episode; phi(s) is recomputed under the new prompt from the cached frame.

        Args:
            prompt: the new goal text.

        Raises:
            TypeError: the potential is not a ``RewardModel``.
            ValueError: ``prompt`` is empty.

        Warns:
            OutsideTrainingWarning: ``prompt`` is not one of the model's training prompts.
        """
        if not isinstance(self.potential, ModelPotential):
            raise TypeError("only a RewardModel potential takes prompts")
        if prompt != self.potential.prompt:
            self.potential.set_prompt(prompt)
            if self._phi is not None:
                self._phi = float(self.potential.rescore_cached()[0])

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """Reset the env and compute phi of its first state.

        Args:
            seed: passed to the env's ``reset``.
            options: passed to the env's ``reset``.

        Returns:
            The env's ``(obs, info)``; ``info`` gains ``rdino/potential`` and ``rdino/prompt``.

        Raises:
            ValueError: the potential is not finite.
        """
        obs, info = self.env.reset(seed=seed, options=options)
        self._t = 0
        self._phi = float(check_finite(self.potential(self.env, obs, info), "reset"))
        info[f"{NS}/potential"] = self._phi
        info[f"{NS}/prompt"] = self.prompt
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        """Step the env and shape its reward (phi of a terminal state is 0 and is not rendered).

        Args:
            action: the env's action.

        Returns:
            ``(obs, reward, terminated, truncated, info)``: ``reward`` is the shaped one; ``info`` gains
            ``original_env_rew``, ``rdino/potential``, ``rdino/shaping``, ``rdino/base_reward``, ``rdino/prompt``.

        Raises:
            RuntimeError: ``reset`` was not called first.
            ValueError: the potential is not finite.
        """
        if self._phi is None:
            raise RuntimeError("call reset() before step()")
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        phi_next = 0.0 if terminated else self.potential(self.env, obs, info)  # not rendered when terminal
        base = base_reward_value(self.base_reward, obs, float(env_reward), info)
        reward, shaping, phi_next = (float(x) for x in pbrs(self._phi, phi_next, terminated, base, self.gamma,
                                                            self.scale))
        record_shaping(info, env_reward, phi_next, shaping, base, self.prompt)
        self._phi = phi_next
        self._t += 1
        if self.prompt_schedule is not None and not (terminated or truncated):
            self.set_prompt(self.prompt_schedule(self._t, info))
        return obs, reward, terminated, truncated, info
