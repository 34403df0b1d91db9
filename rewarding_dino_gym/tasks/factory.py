"""Task envs: Meta-World MT1 envs, the pick-cube Franka env and any :class:`~.spec.TaskSpec`'s env, their
TCP positions and experts.

:func:`make_task_env` and :func:`expert_policy` read a task's spec (:func:`~.catalogue.get_task`), so collection,
shaping and registration treat the catalogue's tasks and a user's own alike.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Iterator
from contextlib import contextmanager
from functools import lru_cache
from typing import Any

import gymnasium as gym
import numpy as np

from rewarding_dino_gym.rendering.headless_gl import use_headless_gl
from rewarding_dino_gym.tasks.catalogue import get_task
from rewarding_dino_gym.tasks.pick_cube import PICK_CUBE_ENV_ID  # importing it registers the plain pick-cube env
from rewarding_dino_gym.tasks.spec import TaskSpec

use_headless_gl()

import metaworld  # noqa: E402  (after use_headless_gl: MuJoCo reads MUJOCO_GL at import)
from metaworld.policies import ENV_POLICY_MAP  # noqa: E402  (after use_headless_gl: MuJoCo reads MUJOCO_GL at import)


def make_metaworld_env(task: str, seed: int | None = 0, max_episode_steps: int | None = None,
                       record_episode_statistics: bool = False, **kwargs: Any) -> Any:
    """One Meta-World v3 MT1 env without rendering (the wrappers render; :mod:`rewarding_dino_gym.rendering.renderer`).

    ``reset(seed=s)`` reseeds it (:class:`MetaWorldSeeding`), so vector envs' ``seed + i`` give distinct layouts.
    Its observation space declares the goal dims 36:39 with the bounds the goal takes (:class:`MetaWorldGoalBounds`).

    Args:
        task: the Meta-World v3 task (``"drawer-open-v3"``).
        seed: fixes the env's randomness: Meta-World builds 50 object/goal variants from it and draws one per
            reset (None: seed 0's variants, drawn from fresh entropy).
        max_episode_steps: the truncation (None: Meta-World's 500).
        record_episode_statistics: keep the ``RecordEpisodeStatistics`` Meta-World's ``gym.make`` wraps its env
            in. Off by default: that inner one records the *unshaped* return and makes a user's own
            ``RecordEpisodeStatistics`` (CleanRL's stack) assert at the first episode end.
        **kwargs: passed to ``gym.make("Meta-World/MT1", ...)``.

    Returns:
        The env.

    Raises:
        ValueError: not a Meta-World v3 task.

    Example:
        >>> env = make_metaworld_env("drawer-open-v3", seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, env.spec.max_episode_steps
        ((39,), 500)
    """
    names = metaworld_task_names()
    if task not in names:
        raise ValueError(f"unknown Meta-World task {task!r}; v3 tasks are e.g. {names[:5]} ... ({len(names)} in all)")
    # gymnasium's passive checker would wrap Meta-World's own env, inside the gym.make, whose goal dims are declared
    # 0..0 (MetaWorldGoalBounds fixes them outside it): it would warn from every env and worker about that alone.
    kwargs.setdefault("disable_env_checker", True)
    with _memoised_variants():
        env = gym.make("Meta-World/MT1", env_name=task, seed=CANONICAL_VARIANTS_SEED if seed is None else int(seed),
                       max_episode_steps=max_episode_steps, terminate_on_success=False, **kwargs)
    if seed is None:  # the canonical variants, drawn from fresh entropy until reset(seed=...)
        env.unwrapped.seed(int(np.random.SeedSequence().generate_state(1)[0]))
    return MetaWorldGoalBounds(MetaWorldSeeding(env if record_episode_statistics else without_episode_statistics(env)))


@lru_cache(maxsize=256)
def _mt1_variants(task: str, seed: int) -> tuple[Any, ...]:
    """MT1's train tasks (its 50 object/goal variants) for ``(task, seed)``, built once per process.

    Meta-World builds them at every ``gym.make`` by resetting a throw-away env 50 times, most of a make's time (a
    second make takes 0.34 s instead of 2.66 s on 2 busy cores: ``benchmarks/bench_collect.py``). They depend only
    on the seed (``_make_tasks`` seeds NumPy's global generator and restores it after), and each ``Task`` is an
    immutable named tuple, so one copy serves every env of a process."""
    return tuple(_MT1(task, seed=seed).train_tasks)


class _MemoisedMT1(metaworld.MT1):
    """``metaworld.MT1`` whose seeded variants come from :func:`_mt1_variants` (an unseeded one is built anew)."""

    def __init__(self, env_name: str, seed: int | None = None) -> None:
        if seed is None:
            super().__init__(env_name, seed=seed)
            return
        metaworld.Benchmark.__init__(self)
        self._train_tasks = list(_mt1_variants(env_name, int(seed)))  # first: an unknown name fails as in MT1
        cls = metaworld.ALL_V3_ENVIRONMENTS[env_name]
        self._train_classes, self._test_classes = OrderedDict([(env_name, cls)]), OrderedDict([(env_name, cls)])
        self._test_tasks = []


_MT1 = metaworld.MT1
_SWAP = threading.Lock()


@contextmanager
def _memoised_variants() -> Iterator[None]:
    """Meta-World's MT1 entry point with memoised variants, for the one ``gym.make`` inside (the entry point looks
    ``MT1`` up in its module at call time; the lock keeps threads' makes from seeing each other's swap)."""
    with _SWAP:
        metaworld.MT1 = _MemoisedMT1
        try:
            yield
        finally:
            metaworld.MT1 = _MT1


# MT1's 50 object/goal variants depend on the seed given at make; an env made without one uses this seed's list,
# so that reset(seed=s) gives the same layout in every process (gymnasium's promise), whatever else is random.
CANONICAL_VARIANTS_SEED = 0


class MetaWorldSeeding(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Makes ``reset(seed=s)`` of a Meta-World MT1 env pick its object/goal layout from ``s``, as gymnasium envs do.

    Meta-World 3.1.1 ignores ``reset(seed=)`` (``SawyerXYZEnv.reset``): its layout is one of the benchmark's 50
    variants, drawn at every reset by ``RandomTaskSelectWrapper`` from the base env's ``np_random``, seeded only at
    ``gym.make``. So a vector env's ``reset(seed=s)`` (sub-env i: ``s + i``) left all sub-envs identical. Here a
    seeded reset first reseeds the base env (``SawyerXYZEnv.seed``, Meta-World's own way), so the layout, and
    everything after it, follows ``s``; unseeded resets continue that stream, as before.

    Args:
        env: a Meta-World MT1 env.

    Example:
        >>> env = make_metaworld_env("window-close-v3")
        >>> goal = lambda s: env.reset(seed=s)[0][36:39].round(3).tolist()
        >>> goal(1) == goal(1), goal(1) != goal(2)
        (True, True)
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)  # so env.spec.make() remakes the chain, as gymnasium's do
        super().__init__(env)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        """Reset; a seed reseeds the base env first, so the layout follows it.

        Args:
            seed: the layout's seed; None: continue the stream.
            options: passed to the env's ``reset``.

        Returns:
            The env's ``(obs, info)``.
        """
        if seed is not None:
            self.env.unwrapped.seed(int(seed))
        return self.env.reset(seed=seed, options=options)


# Meta-World's observations: hand, gripper, objects (18 dims), the same of the previous step (18), then the goal
GOAL_DIMS = slice(36, 39)
# A goal dim that a task's goal_space fixes (low == high) is declared this much wider each side: the margin Meta-World
# itself gives fixed goal dims in other tasks (basketball-v3's z: 0.2499..0.2501, bin-picking-v3's x 0.1199..0.1201)
GOAL_TOLERANCE = 1e-4


def metaworld_observation_space(env: gym.Env) -> gym.spaces.Box:
    """``env``'s observation space with the goal dims (36:39) bounded by the task's ``goal_space``.

    Meta-World 3.1.1 builds ``observation_space`` in the env's constructor, while the env is still partially
    observable, so the goal dims get bounds 0..0. MT1's tasks make it fully observable (``set_task``), after which
    every observation carries the goal: ``_target_pos``, inside the task's ``goal_space`` (reset observations of
    the 50 seed-0 variants of all 50 v3 tasks were checked; ``tests/tasks/test_factory.py`` repeats it for a few).
    ``goal_space``'s bounds are also what Meta-World itself clips step observations to then
    (``SawyerXYZEnv.sawyer_observation_space``, used by ``step``), so they are the honest bounds.

    Where ``goal_space`` fixes a dim (7 tasks, e.g. assembly-v3's z), it is widened by :data:`GOAL_TOLERANCE` each
    side: a zero-width dim makes gymnasium's checker warn ("maximum and minimum values are equal") and any
    ``(x - low) / (high - low)`` normaliser divide by zero. The other dims keep Meta-World's bounds: hand
    ``_HAND_SPACE``, gripper -1..1, objects ±inf (an object can be pushed off the table or flung by an unstable
    step: no finite bound holds).

    Args:
        env: a Meta-World v3 env.

    Returns:
        The corrected observation space.

    Raises:
        TypeError: ``env`` is not a Meta-World v3 env (39-d observations, a 3-d ``goal_space``).
    """
    declared, goal = env.observation_space, getattr(env.unwrapped, "goal_space", None)
    fix = "pass a Meta-World v3 env (make_metaworld_env's, or metaworld.ALL_V3_ENVIRONMENTS[task]())"
    if not isinstance(declared, gym.spaces.Box) or declared.shape != (39,):
        raise TypeError(f"expected a Meta-World v3 env's 39-d Box observation space, got {declared!r}: {fix}")
    if not isinstance(goal, gym.spaces.Box) or goal.shape != (3,):
        raise TypeError(f"expected a Meta-World v3 env's 3-d Box goal_space, got {goal!r} "
                        f"(env {type(env.unwrapped).__name__}): {fix}")
    low, high = declared.low.copy(), declared.high.copy()
    fixed = goal.low == goal.high
    low[GOAL_DIMS] = np.where(fixed, goal.low - GOAL_TOLERANCE, goal.low)
    high[GOAL_DIMS] = np.where(fixed, goal.high + GOAL_TOLERANCE, goal.high)
    return gym.spaces.Box(low, high, dtype=declared.dtype)


class MetaWorldGoalBounds(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Declares a Meta-World MT1 env's observation space with goal bounds its observations keep
    (:func:`metaworld_observation_space`); observations, rewards and infos pass through unchanged.

    Not an ``ObservationWrapper``: no observation is transformed, only the declaration is corrected, so that
    gymnasium's ``check_env`` and TorchRL's ``check_env_specs`` (which compare observations with the declared space)
    pass. It records its constructor's arguments, so ``env.spec.make()`` remakes it.

    Args:
        env: a Meta-World v3 env.

    Raises:
        TypeError: ``env`` is not one.

    Example:
        >>> env = make_metaworld_env("drawer-open-v3")
        >>> env.observation_space.contains(env.reset(seed=0)[0])
        True
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)
        super().__init__(env)
        self.observation_space = metaworld_observation_space(env)


def without_episode_statistics(env: Any) -> Any:
    """``env`` with every ``RecordEpisodeStatistics`` unlinked from its wrapper chain (for envs made here).

    Args:
        env: a wrapped env (its chain is changed in place).

    Returns:
        The env, its outermost wrapper dropped too if it was one.
    """
    return without_wrappers(env, (gym.wrappers.RecordEpisodeStatistics,))


def without_wrappers(env: Any, kinds: tuple[type[gym.Wrapper], ...]) -> Any:
    """``env`` with every wrapper of one of ``kinds`` unlinked from its wrapper chain (for envs made here).

    Args:
        env: a wrapped env (its chain is changed in place).
        kinds: the wrapper classes to drop.

    Returns:
        The env, its outermost wrapper dropped too if it was one of ``kinds``.

    Example:
        >>> import gymnasium as gym
        >>> env = gym.wrappers.RecordEpisodeStatistics(gym.wrappers.ClipAction(gym.make("Pendulum-v1")))
        >>> type(without_wrappers(env, (gym.wrappers.RecordEpisodeStatistics,))).__name__
        'ClipAction'
    """
    outer = env
    while isinstance(outer, gym.Wrapper):
        inner = outer.env
        if isinstance(inner, kinds):
            outer.env = inner.env
            continue
        outer = inner
    # the chain below ``env`` is clean now, so at most the outermost wrapper itself is left to drop
    return env.env if isinstance(env, kinds) else env


def make_task_env(task: str | TaskSpec, seed: int | None = 0, max_episode_steps: int | None = None,
                  **kwargs: Any) -> Any:
    """The env of any task (a name :func:`~.catalogue.get_task` knows, or a :class:`~.spec.TaskSpec`), its
    randomness fixed by ``seed``: :meth:`TaskSpec.make_env <.spec.TaskSpec.make_env>`.

    Meta-World tasks: :func:`make_metaworld_env`. ``pick-cube``: :func:`make_pick_cube_env`.

    Args:
        task: a task name or spec.
        seed: fixes the env's randomness.
        max_episode_steps: the truncation; None: the task's own.
        **kwargs: passed to the task's env factory.

    Returns:
        The env (no reward wrapper: the env's own reward).

    Raises:
        ValueError: an unknown task.

    Example:
        >>> env = make_task_env("pick-cube", seed=0, max_episode_steps=50)
        >>> env.spec.max_episode_steps, "success" in env.reset(seed=0)[1]
        (50, True)
    """
    if max_episode_steps is not None:
        kwargs["max_episode_steps"] = max_episode_steps
    return get_task(task).make_env(seed=seed, **kwargs)


def make_pick_cube_env(seed: int | None = 0, max_episode_steps: int | None = None, **kwargs: Any) -> Any:
    """``gym.make(PICK_CUBE_ENV_ID)``, reset once with ``seed`` so later unseeded resets continue one seeded stream,
    as a Meta-World env's do.

    Args:
        seed: the first reset's seed.
        max_episode_steps: the truncation; None: the id's 500.
        **kwargs: passed to ``gym.make`` (:class:`~rewarding_dino_gym.tasks.pick_cube.env.PickCubeEnv`'s
            arguments).

    Returns:
        The env.
    """
    kwargs.pop("record_episode_statistics", None)  # the pick-cube env never adds one
    env = gym.make(PICK_CUBE_ENV_ID, max_episode_steps=max_episode_steps, **kwargs)
    env.reset(seed=None if seed is None else int(seed))
    return env


def metaworld_task_names() -> list[str]:
    """The task names of the installed Meta-World's MT1 benchmark.

    Returns:
        The names, sorted.
    """
    return sorted(metaworld.MT1.ENV_NAMES) if hasattr(metaworld.MT1, "ENV_NAMES") else sorted(
        metaworld.ALL_V3_ENVIRONMENTS)


def tcp_position(env: Any) -> np.ndarray:
    """Tool-centre point (between the fingers), metres (``tcp_center`` of Meta-World's and the pick-cube env).

    Args:
        env: a Meta-World or pick-cube env.

    Returns:
        ``xyz``, float64 ``(3,)``.
    """
    return np.asarray(env.unwrapped.tcp_center, dtype=np.float64).copy()


def expert_policy(task: str | TaskSpec) -> Any:
    """The task's expert: an object with ``get_action(obs)`` (Meta-World's policies' interface).

    Args:
        task: a task name or spec.

    Returns:
        The expert.

    Raises:
        ValueError: the task has none.

    Example:
        >>> env = make_task_env("drawer-open-v3", seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> expert_policy("drawer-open-v3").get_action(obs).shape
        (4,)
    """
    expert = get_task(task).make_expert()
    if expert is None:
        name = getattr(task, "name", task)
        raise ValueError(f"task {name!r} has no expert: set its TaskSpec.expert, or collect random episodes only "
                         "(--expert-episodes 0)")
    return expert


def metaworld_expert(task: str) -> Any:
    """Meta-World's scripted policy of ``task``.

    Args:
        task: a Meta-World v3 task.

    Returns:
        The policy (``get_action(obs)``).

    Raises:
        ValueError: Meta-World has none for it.
    """
    if task not in ENV_POLICY_MAP:
        raise ValueError(f"no scripted expert for {task!r}")
    return ENV_POLICY_MAP[task]()
