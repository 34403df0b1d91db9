"""Gymnasium ids: ``RewardingDINO/<task>-v3`` (success + learned-potential shaping) and
``RewardingDINO/<task>-sparse-v3`` (success only, the sparse baseline) for every Meta-World v3 task; for the
pick-cube Franka task ``RewardingDINO/pick-cube-v0`` / ``RewardingDINO/pick-cube-sparse-v0`` and the plain env
``RewardingDINO/FrankaPickCube-v0`` (its own dense reward, like a Meta-World env's).

Each shaped id's entry point carries a docstring saying which shipped head covers its task
(``gym.spec(id).entry_point.__doc__``); ids no shipped head covers also warn when made with the default head.

``import rewarding_dino_gym`` registers them (cheaply: no Meta-World or torch import until ``gym.make``);
``gym.make("rewarding_dino_gym:RewardingDINO/drawer-open-v3")`` works without the import.

As with gymnasium's own ids, ``env.spec`` is the id's (with the make kwargs), ``gym.make(env.spec)`` and
``env.spec.make()`` remake the same wrapper stack, and the episode limit is gymnasium's one ``TimeLimit`` around the
id (``gym.make(id, max_episode_steps=N)`` replaces it; :func:`as_registered`).
"""

from __future__ import annotations

import json
import os
from typing import Any

import gymnasium as gym

import rewarding_dino_gym.make as env_factories  # by module: registration.make_shaped & co. are 0.2 names
from rewarding_dino_gym._deprecated import moved_names
from rewarding_dino_gym.common.defaults import DEFAULT_MAX_STEPS, DEFAULT_SCALE
from rewarding_dino_gym.hub.load import coverage_note
from rewarding_dino_gym.tasks.catalogue import (
    METAWORLD_ENV,
    PICK_CUBE_ENV,
    add_task,
    get_task,
    is_builtin,
    metaworld_v3_tasks,
)
from rewarding_dino_gym.tasks.pick_cube import PICK_CUBE_ENV_ID
from rewarding_dino_gym.tasks.spec import TaskSpec, _is_import_path

NAMESPACE = "RewardingDINO"

# 0.2 homes of names that 0.3 moved out of this module (it keeps the ids), for one release
__getattr__ = moved_names(__name__, {
    "make_shaped": "rewarding_dino_gym.make", "make_shaped_vec": "rewarding_dino_gym.make",
    "make_sparse": "rewarding_dino_gym.make", "make_dense": "rewarding_dino_gym.make",
    "SparseSuccessReward": "rewarding_dino_gym.make", "check_potential": "rewarding_dino_gym.make",
    "load_model": "rewarding_dino_gym.hub.load:load_head", "model_for_task": "rewarding_dino_gym.hub.load",
    "shipped_coverage": "rewarding_dino_gym.hub.load", "coverage_note": "rewarding_dino_gym.hub.load",
    "default_prompt": "rewarding_dino_gym.tasks.catalogue",
    "shipped_or_path": "rewarding_dino_gym.hub.registry", "read_registry": "rewarding_dino_gym.hub.registry",
    "entry_dir": "rewarding_dino_gym.hub.registry", "PACKAGE_WEIGHTS": "rewarding_dino_gym.hub.registry",
    "REPO_WEIGHTS": "rewarding_dino_gym.hub.registry:PACKAGE_WEIGHTS",
    "default_weights": "rewarding_dino_gym.hub.registry:default_head",
    "shipped_weights": "rewarding_dino_gym.hub.registry:shipped_head",
    "HEAD_WEIGHTS_ENV_VAR": "rewarding_dino_gym.hub.registry:HEAD_ENV_VAR",
})


def episode_steps(task: str | TaskSpec) -> int | None:
    """The ``max_episode_steps`` the ids of ``task`` are registered with: the episode length of the gymnasium
    ``TimeLimit`` its env would carry inside (Meta-World's 500, the plain pick-cube id's, a user's gymnasium id's,
    or ``env_kwargs["max_episode_steps"]``). None: no such inner limit is known (a user's own factory, whose env
    ends its episodes itself); those ids keep whatever the factory returns.

    Known without building the env (registering an id must not import Meta-World).

    Args:
        task: a task name or spec.

    Returns:
        The episode length, or None.

    Example:
        >>> episode_steps("drawer-open-v3"), episode_steps("pick-cube")
        (500, 500)
    """
    spec = get_task(task)
    if "max_episode_steps" in spec.env_kwargs:
        return spec.env_kwargs["max_episode_steps"]
    if spec.env == METAWORLD_ENV:
        return DEFAULT_MAX_STEPS  # Meta-World v3's max_path_length, the limit of its own TimeLimit
    if spec.env == PICK_CUBE_ENV:
        return gym.spec(PICK_CUBE_ENV_ID).max_episode_steps
    if not _is_import_path(spec.env):  # a gymnasium id: its registered limit, if its module is loaded yet
        registered = gym.registry.get(spec.env.partition(":")[2] or spec.env)
        return None if registered is None else registered.max_episode_steps
    return None


# Wrappers that gymnasium's make puts around an env, found inside an entry point's env whenever it was built by
# an inner gym.make (Meta-World's MT1, the plain pick-cube id, a user's gymnasium id). The outer make adds its own
# (from the id's spec: OrderEnforcing, TimeLimit, PassiveEnvChecker if asked); inner ones would both double them
# and, through their env.spec overrides, write max_episode_steps / disable_env_checker into the id's spec, so
# gym.make(env.spec) would add a second set.
_MAKE_WRAPPERS: tuple[type[gym.Wrapper], ...] = (gym.wrappers.OrderEnforcing, gym.wrappers.PassiveEnvChecker)


def as_registered(env: gym.Env, task: str | TaskSpec) -> gym.Env:
    """An entry point's ``env`` as gymnasium's make expects it: without the wrappers of an inner ``gym.make``
    (``OrderEnforcing``, ``PassiveEnvChecker``; the inner ``TimeLimit`` too where the id is registered with its
    limit, :func:`episode_steps`), and with no spec cached, so ``env.spec`` derives from the registered spec that
    make sets on ``env.unwrapped``.

    Why: an inner ``gym.make`` (Meta-World's) computes and caches ``env.spec`` in every wrapper it passes, so
    ``gym.make(id).spec`` was Meta-World's ``Meta-World/MT1`` spec, and ``gym.make(env.spec)`` rebuilt its
    wrappers (``RecordEpisodeStatistics``, a second ``TimeLimit``) around a raw MT1 env.

    Args:
        env: the env an entry point built (its wrapper chain is changed in place).
        task: its task.

    Returns:
        The env to hand to gymnasium's make.
    """
    from rewarding_dino_gym.tasks.factory import without_wrappers  # heavy: Meta-World/MuJoCo; import registers ids only

    inner_limit = (gym.wrappers.TimeLimit,) if episode_steps(task) is not None else ()
    env = without_wrappers(env, _MAKE_WRAPPERS + inner_limit)
    wrapper = env
    while isinstance(wrapper, gym.Wrapper):
        wrapper._cached_spec = None  # the inner make's spec; recomputed from env.unwrapped.spec on first use
        wrapper = wrapper.env
    return env


def sparse_entry_point(task: str, **kwargs: Any) -> gym.Env:
    """``gym.make`` entry point of the sparse ids: :func:`~rewarding_dino_gym.make.make_sparse`,
    :func:`as_registered`.

    Args:
        task: the task.
        **kwargs: ``gym.make``'s keyword arguments, passed to ``make_sparse``.

    Returns:
        The env.
    """
    return as_registered(env_factories.make_sparse(task, **kwargs), task)


def dense_entry_point(task: str, **kwargs: Any) -> gym.Env:
    """``gym.make`` entry point of the dense ids: :func:`~rewarding_dino_gym.make.make_dense`,
    :func:`as_registered`.

    Args:
        task: the task.
        **kwargs: ``gym.make``'s keyword arguments, passed to ``make_dense``.

    Returns:
        The env.
    """
    return as_registered(env_factories.make_dense(task, **kwargs), task)


class ShapedEntryPoint:
    """``gym.make`` entry point of one shaped id: :func:`~rewarding_dino_gym.make.make_shaped`
    (:func:`as_registered`), documented with the task's head coverage.

    Args:
        task: the task of the id.

    Example:
        >>> import gymnasium as gym, rewarding_dino_gym
        >>> print(gym.spec("RewardingDINO/bin-picking-v3").entry_point.__doc__.splitlines()[0])  # doctest: +ELLIPSIS
        bin-picking-v3: ... NO shipped head was trained on bin-picking-v3: ...
    """

    def __init__(self, task: str) -> None:
        self.task = task
        # the instance's own docstring (read by help() and gym.spec(id).entry_point.__doc__)
        self.__doc__ = (f"{task}: sparse success reward + potential-based shaping with a learned potential "
                        f"(default: the shipped default head, scale {DEFAULT_SCALE:g}). {coverage_note(task)}\n\n"
                        + (env_factories.make_shaped.__doc__ or ""))

    def __call__(self, **kwargs: Any) -> gym.Env:
        """The shaped env of the task.

        Args:
            **kwargs: ``gym.make``'s keyword arguments, passed to ``make_shaped``.

        Returns:
            The env.
        """
        return as_registered(env_factories.make_shaped(**{"task": self.task, **kwargs}), self.task)

    def __repr__(self) -> str:
        return f"ShapedEntryPoint({self.task!r})"

    # env.spec is a deep copy (gymnasium copies it at every wrapper): equal by task, as string entry points are,
    # so an env's spec equals the spec of its remake
    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and isinstance(other, ShapedEntryPoint) and other.task == self.task

    def __hash__(self) -> int:
        return hash((type(self).__name__, self.task))


class ShapedVectorEntryPoint(ShapedEntryPoint):
    """``gym.make_vec`` entry point of one shaped id: :func:`~rewarding_dino_gym.make.make_shaped_vec` (one encoder
    pass per step).

    Args:
        task: the task of the id.

    Example:
        >>> import gymnasium as gym, rewarding_dino_gym
        >>> envs = gym.make_vec("RewardingDINO/window-close-v3", num_envs=2, potential="analytic", seed=0)
        >>> obs, info = envs.reset(seed=0)
        >>> bool((obs[0, 36:39] != obs[1, 36:39]).any())  # sub-envs seeded apart: two goals
        True
        >>> envs.close()
    """

    def __init__(self, task: str) -> None:
        self.task = task
        self.__doc__ = f"{task}, vectorised: {coverage_note(task)}\n\n" + (env_factories.make_shaped_vec.__doc__ or "")

    def __call__(self, **kwargs: Any) -> gym.vector.VectorEnv:
        """The shaped vector env of the task.

        Args:
            **kwargs: ``gym.make_vec``'s keyword arguments (``num_envs``, ``vector_kwargs`` ... included), passed
                to ``make_shaped_vec``.

        Returns:
            The vector env.
        """
        return env_factories.make_shaped_vec(**{"task": self.task, **kwargs})

    def __repr__(self) -> str:
        return f"ShapedVectorEntryPoint({self.task!r})"


# pick-cube's ids (the task is not a Meta-World v3 task, so it carries its own version)
PICK_CUBE_TASK = "pick-cube"


REWARDS = ("shaped", "sparse", "dense")


def env_id(task: str, sparse: bool = False, reward: str | None = None) -> str:
    """The registered id of ``task``: ``RewardingDINO/drawer-open-v3`` / ``-sparse-v3`` / ``-dense-v3``; pick-cube's
    and a registered task's ``-v0`` ids (``RewardingDINO/lift-v0`` ...; pick-cube's dense env is
    ``RewardingDINO/FrankaPickCube-v0``).

    Args:
        task: a task name.
        sparse: the sparse id (the same as ``reward="sparse"``).
        reward: ``"shaped"`` (default), ``"sparse"`` or ``"dense"``.

    Returns:
        The id.

    Raises:
        ValueError: an unknown ``reward``.

    Example:
        >>> env_id("drawer-open-v3"), env_id("drawer-open-v3", sparse=True), env_id("pick-cube", reward="dense")
        ('RewardingDINO/drawer-open-v3', 'RewardingDINO/drawer-open-sparse-v3', 'RewardingDINO/FrankaPickCube-v0')
    """
    reward = reward or ("sparse" if sparse else "shaped")
    if reward not in REWARDS:
        raise ValueError(f"reward must be one of {REWARDS}, got {reward!r}")
    if task == PICK_CUBE_TASK and reward == "dense":
        return PICK_CUBE_ENV_ID
    name, version = (task.removesuffix("-v3"), "v3") if task in metaworld_v3_tasks() else (task, "v0")
    return f"{NAMESPACE}/{name}-{'' if reward == 'shaped' else reward + '-'}{version}"


def _register_ids(task: str, dense: bool = True) -> None:
    # the episode limit is gymnasium's TimeLimit around the id (as for its own ids), so that
    # gym.make(id, max_episode_steps=N) and gym.make(env.spec) give one limit; the entry points drop the inner one
    # gymnasium's passive env checker runs on the first reset and step, as for its own ids: the declared spaces hold
    # (tasks.factory.MetaWorldGoalBounds gives Meta-World's goal dims their real bounds)
    common = {"max_episode_steps": episode_steps(task)}
    gym.register(env_id(task), entry_point=ShapedEntryPoint(task), vector_entry_point=ShapedVectorEntryPoint(task),
                 **common)
    gym.register(env_id(task, sparse=True), entry_point="rewarding_dino_gym.registration:sparse_entry_point",
                 kwargs={"task": task}, **common)
    if dense:
        gym.register(env_id(task, reward="dense"), entry_point="rewarding_dino_gym.registration:dense_entry_point",
                     kwargs={"task": task}, **common)


def register_envs() -> None:
    """Register the ids of every Meta-World v3 task and of pick-cube (what ``import rewarding_dino_gym`` does; ids
    registered already are left as they are)."""
    for task in [*metaworld_v3_tasks(), PICK_CUBE_TASK]:
        if env_id(task) not in gym.registry:
            _register_ids(task, dense=task != PICK_CUBE_TASK)


def register_task(spec: TaskSpec | str | os.PathLike) -> list[str]:
    """Make a user's own task (a :class:`~.tasks.spec.TaskSpec` or a task file) known in this process and register
    its ids ``RewardingDINO/<name>-v0`` (shaped), ``-sparse-v0`` and ``-dense-v0`` (its label as the reward), as
    the catalogue's; returns them. Registering the same spec again is a no-op; another spec of that name is
    refused.

    Args:
        spec: a :class:`~rewarding_dino_gym.tasks.spec.TaskSpec` or the path of a task file (its JSON).

    Returns:
        The ids registered: shaped, sparse, dense.

    Raises:
        ValueError: ``spec`` takes a catalogue or Meta-World task's name, or another spec of that name is
            registered in this process.

    Example:
        >>> import gymnasium as gym
        >>> from rewarding_dino_gym import TaskSpec, register_task
        >>> register_task(TaskSpec(name="doc-reacher", env="Reacher-v5", prompts=("touch the red dot",)))
        ['RewardingDINO/doc-reacher-v0', 'RewardingDINO/doc-reacher-sparse-v0', 'RewardingDINO/doc-reacher-dense-v0']
        >>> gym.spec("RewardingDINO/doc-reacher-sparse-v0").max_episode_steps  # Reacher-v5's own limit
        50
    """
    spec = spec if isinstance(spec, TaskSpec) else TaskSpec.from_file(spec)
    if is_builtin(spec.name):
        raise ValueError(f"{spec.name!r} is a catalogue/Meta-World task, registered already; name your task otherwise")
    add_task(spec)
    if env_id(spec.name) not in gym.registry:
        _register_ids(spec.name)
    return [env_id(spec.name, reward=r) for r in REWARDS]


def register_head_tasks(head: str | os.PathLike, trust_remote_code: bool = False) -> list[str]:
    """Register every user task a head recorded (``config.json``'s ``training.task_specs``): its ids then make
    the env it was trained on.

    A recorded spec names code (its env factory, success test ...). Unless ``trust_remote_code``, only this
    package's own task modules and registered gymnasium ids are accepted: a spec naming anything else is refused
    (:class:`~rewarding_dino_gym.common.trust.UntrustedCodeError`) before anything is imported or registered.

    Args:
        head: a model directory, a shipped head's name or a hub repo.
        trust_remote_code: accept recorded specs that name code outside this package.

    Returns:
        The shaped ids registered (one per recorded task; [] for a head trained on built-in tasks only).

    Raises:
        FileNotFoundError: ``head`` is not a model directory.
        rewarding_dino_gym.common.trust.UntrustedCodeError: a recorded spec names outside code and
            ``trust_remote_code`` is False (nothing is registered).
        ValueError: a recorded task's name is taken by another spec in this process.

    Example:
        >>> from rewarding_dino_gym import register_head_tasks
        >>> register_head_tasks("rdino-surrogate-v2-s16d4-64m02-24task")  # Meta-World tasks only: nothing to add
        []
    """
    from rewarding_dino_gym.hub.resolve import resolve_head  # heavy: huggingface_hub; import registers ids only

    path = resolve_head(str(head)) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"head={str(head)!r} is not a model directory (no config.json)")
    recorded = json.loads(path.read_text()).get("training", {}).get("task_specs", {})
    origin = f"the head {str(head)!r} (config.json, training.task_specs)"
    specs = [TaskSpec.from_record(d, origin, trust_remote_code) for d in recorded.values()]
    for spec in specs:
        spec.check_trusted()  # all refused before any is registered
    return [register_task(spec)[0] for spec in specs]
