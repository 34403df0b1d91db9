"""The envs the registered ids build: a task shaped by a learned (or the analytic) potential, as one env or a
vector env, and its sparse and dense baselines.

``gym.make("RewardingDINO/<task>-v3", **kwargs)`` is :func:`make_shaped` (``gym.make_vec`` of it is
:func:`make_shaped_vec`), ``-sparse-v3`` is :func:`make_sparse` and ``-dense-v3`` is :func:`make_dense`
(:mod:`rewarding_dino_gym.registration` registers them). Call these directly for a task object
(:class:`~rewarding_dino_gym.tasks.spec.TaskSpec`) that has no id, or without gymnasium's wrappers.

Every function here imports MuJoCo, torch and the model only when called, so that the registration, which imports
this module, stays cheap.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode

from rewarding_dino_gym._deprecated import renamed_kwarg
from rewarding_dino_gym.common.defaults import DEFAULT_BASE_REWARD, DEFAULT_GAMMA, DEFAULT_SCALE, BaseReward
from rewarding_dino_gym.hub.load import model_for_task
from rewarding_dino_gym.tasks.catalogue import default_prompt, get_task
from rewarding_dino_gym.tasks.spec import TaskSpec

POTENTIALS = ("model", "analytic")


def check_potential(potential: str) -> None:
    """Refuse a potential other than ``"model"`` (the learned head) or ``"analytic"`` (the oracle).

    Args:
        potential: the ``potential=`` argument.

    Raises:
        ValueError: it is neither of :data:`POTENTIALS`.

    Example:
        >>> check_potential("analytic")
        >>> check_potential("oracle")
        Traceback (most recent call last):
        ...
        ValueError: potential must be one of ('model', 'analytic') (...), got 'oracle'
    """
    if potential not in POTENTIALS:
        raise ValueError(f"potential must be one of {POTENTIALS} ('model': the learned head; 'analytic': the env's "
                         f"analytic reward, an oracle), got {potential!r}")


def _head(where: str, head: str | os.PathLike | None, kwargs: dict[str, Any]) -> tuple[Any, dict[str, Any]]:
    """``head`` and the other keyword arguments, with 0.2's ``weights=`` taken as ``head=`` (it warns)."""
    kwargs = renamed_kwarg(where, {"head": head, **kwargs}, "weights", "head")
    return kwargs.pop("head"), kwargs


def make_shaped(task: str | TaskSpec, head: str | os.PathLike | None = None, prompt: str | None = None,
                potential: str = "model", gamma: float = DEFAULT_GAMMA, scale: float = DEFAULT_SCALE,
                base_reward: BaseReward = DEFAULT_BASE_REWARD, seed: int | None = None, device: str = "cpu",
                precision: str = "auto", encoder_weights: str | None = None, **env_kwargs: Any) -> gym.Env:
    """``task`` with the success reward plus potential-based shaping: what ``gym.make("RewardingDINO/<task>-v3")``
    builds.

    The reward is ``base + scale * (gamma * phi(s') - phi(s))`` (:class:`~rewarding_dino_gym.PBRSRewardWrapper`);
    ``info`` keeps the env's own reward under ``original_env_rew`` and adds ``rdino/potential``,
    ``rdino/shaping``, ``rdino/base_reward`` and ``rdino/prompt``.

    Args:
        task: a catalogue task's name (``"drawer-open-v3"``) or a
            :class:`~rewarding_dino_gym.tasks.spec.TaskSpec`.
        head: the reward head: a model directory, a shipped head's name (``rdino heads list``) or a hub repo
            (``user/repo``); None: ``$RDINO_HEAD``, else the shipped default head.
        prompt: the goal text (default: the task's first catalogue prompt).
        potential: ``"model"`` (the learned head) or ``"analytic"`` (the env's analytic reward / its maximum: an
            oracle that renders nothing).
        gamma: the learner's discount; shaping is potential-based only with the learner's own.
        scale: multiplies the shaping term (default
            :data:`~rewarding_dino_gym.common.defaults.DEFAULT_SCALE`).
        base_reward: ``"success"`` (the env's binary ``info["success"]``), ``"env"`` or ``f(obs, reward, info)``.
        seed: fixes the env's randomness at make (None: fresh entropy); ``reset(seed=s)`` reseeds the layout.
        device: where the model runs.
        precision: the encoder's (``"auto"``: :func:`~.precision.resolve_encoder_numerics`: int8 for the
            surrogate on a CPU with the fast extra and no AMX, else bf16 where native, else fp32),
            ``"bf16"``, ``"fp32"`` or ``"int8"``.
        encoder_weights: this machine's copy of the head's image encoder weights (default: what the head
            recorded; the fingerprint check refuses any other weights).
        **env_kwargs: passed to the task's env factory (e.g. ``max_episode_steps``).

    Returns:
        The shaped env (a :class:`~rewarding_dino_gym.PBRSRewardWrapper`).

    Raises:
        ValueError: an unknown task or potential.
        FileNotFoundError: ``head`` is neither a model directory nor a hub repo this machine can fetch.

    Warns:
        SurrogateHeadWarning: once per head per process, for a head trained on the surrogate encoder.
        OutsideTrainingWarning: the task is not one of the head's training tasks.
        DeprecationWarning: 0.2's ``weights=`` was passed (it is taken as ``head=``).

    Example:
        >>> from rewarding_dino_gym import make_shaped
        >>> env = make_shaped("window-close-v3", potential="analytic", seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> 0.0 <= info["rdino/potential"] <= 1.0
        True
        >>> env.close()
    """
    from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper  # heavy: torch, MuJoCo; import registers ids only
    from rewarding_dino_gym.tasks.factory import make_task_env  # heavy: Meta-World/MuJoCo; import registers ids only

    head, env_kwargs = _head("rewarding_dino_gym.make_shaped", head, env_kwargs)
    check_potential(potential)
    env = make_task_env(task, seed=seed, **env_kwargs)
    if potential == "analytic":
        return PBRSRewardWrapper(env, "analytic", gamma=gamma, scale=scale, base_reward=base_reward)
    model = model_for_task(task, head, device, precision, encoder_weights)
    return PBRSRewardWrapper(env, model, prompt=prompt or default_prompt(task), gamma=gamma, scale=scale,
                             base_reward=base_reward)


def make_shaped_vec(task: str | TaskSpec, num_envs: int = 1, head: str | os.PathLike | None = None,
                    prompt: str | None = None, potential: str = "model", gamma: float = DEFAULT_GAMMA,
                    scale: float = DEFAULT_SCALE, base_reward: BaseReward = DEFAULT_BASE_REWARD,
                    seed: int | None = None, device: str = "cpu", precision: str = "auto",
                    encoder_weights: str | None = None, vector_strategy: str = "sync",
                    autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                    env_wrappers: Sequence[Callable[[gym.Env], gym.Env]] = (), context: str | None = "spawn",
                    overlap_groups: int | None = None, **env_kwargs: Any) -> gym.vector.VectorEnv:
    """``num_envs`` shaped sub-envs of ``task`` scored in **one** encoder pass per vector step: what
    ``gym.make_vec("RewardingDINO/<task>-v3", num_envs)`` builds. Rewards equal ``num_envs`` single
    :func:`make_shaped` envs'.

    Sub-env i is the env ``make_shaped(task, seed=seed + i)`` would wrap, and ``reset(seed=s)`` gives sub-env i
    seed ``s + i``, as gymnasium's vector envs do, so sub-envs differ and a fresh vector env reset with the same
    seed repeats them.

    Args:
        task: a catalogue task's name or a :class:`~rewarding_dino_gym.tasks.spec.TaskSpec`.
        num_envs: the number of sub-envs.
        head: the reward head, as for :func:`make_shaped`.
        prompt: the goal text (default: the task's first catalogue prompt).
        potential: ``"model"`` (the learned head) or ``"analytic"`` (the oracle).
        gamma: the learner's discount.
        scale: multiplies the shaping term.
        base_reward: ``"success"``, ``"env"`` or ``f(obs, reward, info)``.
        seed: sub-env i's seed is ``seed + i`` (None: fresh entropy for each).
        device: where the model runs.
        precision: the encoder's (``"auto"``, ``"bf16"``, ``"fp32"``).
        encoder_weights: this machine's copy of the head's image encoder weights (default: what the head
            recorded).
        vector_strategy: ``"sync"`` (sub-envs in this process) or ``"async"`` (sub-envs step and render in
            worker processes started with ``context``; the model stays in this process).
        autoreset_mode: gymnasium's ``NEXT_STEP`` (default) or ``SAME_STEP`` (what SB3 and CleanRL use).
        env_wrappers: applied to each sub-env, innermost first.
        context: the multiprocessing start method of the async workers.
        overlap_groups: async only: encode groups of sub-envs while later ones step (off by default; slower on
            2 cores in every form measured).
        **env_kwargs: passed to each sub-env's factory.

    Returns:
        A :class:`~rewarding_dino_gym.PBRSVectorWrapper` (``potential="analytic"``: a gymnasium vector env of
        single analytic wrappers, since there is no encoder to batch).

    Raises:
        ValueError: ``num_envs < 1``, an unknown ``vector_strategy`` or potential.

    Warns:
        SurrogateHeadWarning: once per head per process, for a head trained on the surrogate encoder.
        OutsideTrainingWarning: the task is not one of the head's training tasks.
        DeprecationWarning: 0.2's ``weights=`` was passed (it is taken as ``head=``).

    Example:
        >>> from rewarding_dino_gym import make_shaped_vec
        >>> envs = make_shaped_vec("window-close-v3", num_envs=2, potential="analytic", seed=0)
        >>> obs, info = envs.reset(seed=0)
        >>> obs.shape
        (2, 39)
        >>> envs.close()
    """
    from rewarding_dino_gym.shaping import gym_vector  # heavy: torch, MuJoCo; import registers ids only
    from rewarding_dino_gym.tasks.factory import make_task_env  # heavy: Meta-World/MuJoCo; import registers ids only

    head, env_kwargs = _head("rewarding_dino_gym.make_shaped_vec", head, env_kwargs)
    check_potential(potential)
    if int(num_envs) < 1:
        raise ValueError(f"num_envs must be >= 1, got {num_envs}")
    if vector_strategy not in ("sync", "async"):
        raise ValueError(f"vector_strategy must be 'sync' or 'async', got {vector_strategy!r}")
    seeds = [None if seed is None else int(seed) + i for i in range(int(num_envs))]
    task = get_task(task)  # by value: async workers do not know tasks registered in this process
    mode = AutoresetMode(autoreset_mode)
    shaping = {"gamma": gamma, "scale": scale, "base_reward": base_reward}
    if potential == "analytic":
        fns = [partial(_sub_env, make_shaped, task, s, tuple(env_wrappers), {**env_kwargs, **shaping,
                                                                              "potential": "analytic"})
               for s in seeds]
        return gym_vector.vector_env(fns, vector_strategy, mode, context)
    model = model_for_task(task, head, device, precision, encoder_weights)
    fns = [partial(_sub_env, make_task_env, task, s, tuple(env_wrappers), env_kwargs) for s in seeds]
    return gym_vector.PBRSVectorWrapper.from_env_fns(fns, model, prompt or default_prompt(task),
                                                     vectorization=vector_strategy, autoreset_mode=mode,
                                                     context=context, overlap_groups=overlap_groups, **shaping)


def _sub_env(make: Callable[..., gym.Env], task: str | TaskSpec, seed: int | None,
             wrappers: tuple[Callable[[gym.Env], gym.Env], ...], kwargs: dict[str, Any]) -> gym.Env:
    env = make(task, seed=seed, **kwargs)
    for wrap in wrappers:
        env = wrap(env)
    return env


class SparseSuccessReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Reward = the binary success (``info["success"]``: Meta-World's, pick-cube's, or a task spec's success test);
    the env's reward stays in ``info["original_env_rew"]``.

    Args:
        env: an env whose ``info`` carries ``success`` at every step.

    Example:
        >>> import gymnasium as gym, rewarding_dino_gym
        >>> env = gym.make("RewardingDINO/window-close-sparse-v3", seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> reward == float(info["success"]), "original_env_rew" in info
        (True, True)
        >>> env.close()
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)  # so env.spec.make() remakes the chain, as gymnasium's do
        super().__init__(env)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict[str, Any]]:
        """Step the env and pay its success.

        Args:
            action: the action.

        Returns:
            ``(obs, reward, terminated, truncated, info)``: the reward is ``float(info["success"])``, the env's
            own reward is kept in ``info["original_env_rew"]``.
        """
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["original_env_rew"] = float(reward)
        return obs, float(info["success"]), terminated, truncated, info


def make_sparse(task: str | TaskSpec, seed: int | None = None, **env_kwargs: Any) -> gym.Env:
    """``task`` with the binary success as its reward (the sparse baseline, ``RewardingDINO/<task>-sparse-v3``);
    seeded as :func:`make_shaped`.

    Args:
        task: a catalogue task's name or a :class:`~rewarding_dino_gym.tasks.spec.TaskSpec`.
        seed: fixes the env's randomness at make; ``reset(seed=s)`` reseeds the layout.
        **env_kwargs: passed to the task's env factory.

    Returns:
        The env, wrapped in :class:`SparseSuccessReward`.
    """
    from rewarding_dino_gym.tasks.factory import make_task_env  # heavy: Meta-World/MuJoCo; import registers ids only

    return SparseSuccessReward(make_task_env(task, seed=seed, **env_kwargs))


def make_dense(task: str | TaskSpec, seed: int | None = None, **env_kwargs: Any) -> gym.Env:
    """``task`` with its analytic dense reward (the dense baseline, ``RewardingDINO/<task>-dense-v3``; a task spec's
    label), seeded as :func:`make_shaped`.

    Unlike a raw ``gym.make("Meta-World/MT1")``, ``reset(seed=s)`` reseeds the layout and no inner
    ``RecordEpisodeStatistics`` is left (a user's own one records this env's return).

    Args:
        task: a catalogue task's name or a :class:`~rewarding_dino_gym.tasks.spec.TaskSpec`.
        seed: fixes the env's randomness at make; ``reset(seed=s)`` reseeds the layout.
        **env_kwargs: passed to the task's env factory.

    Returns:
        The env, its reward the task's analytic reward.
    """
    from rewarding_dino_gym.tasks.factory import make_task_env  # heavy: Meta-World/MuJoCo; import registers ids only

    return make_task_env(task, seed=seed, label_reward=True, **env_kwargs)
