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
import warnings
from collections.abc import Callable, Sequence
from functools import lru_cache, partial
from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode

from rewarding_dino_gym._deprecated import renamed
from rewarding_dino_gym.common.defaults import (
    DEFAULT_BASE_REWARD,
    DEFAULT_GAMMA,
    DEFAULT_MAX_STEPS,
    DEFAULT_SCALE,
    BaseReward,
)
from rewarding_dino_gym.hub.registry import (  # noqa: F401  (re-exported: their 0.1 home)
    HEAD_WEIGHTS_ENV_VAR,
    PACKAGE_WEIGHTS,
    REPO_WEIGHTS,
    default_weights,
    entry_dir,
    read_registry,
    shipped_or_path,
    shipped_weights,
)
from rewarding_dino_gym.model.precision import uses_bf16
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
def load_model(weights: str | os.PathLike, device: str = "cpu", precision: str = "auto",
               encoder_weights: str | None = None) -> Any:
    """One RewardModel per (weights, device, precision, encoder_weights) per process, shared by all envs made here.

    ``weights``: a model directory or a hub repo (``user/repo``, ``hf-hub:user/repo@rev``: :mod:`.hub`).
    ``precision``: the encoder's (:mod:`.precision`; ``auto``: bf16 autocast where the device runs it natively).
    ``encoder_weights``: where the head's image encoder weights are on this machine (default: what the head
    recorded); the fingerprint check still refuses weights that are not the ones it was trained on.
    However it is called (positional or keyword arguments, a str or a Path), the same head is the same object.
    """
    return _load_model(str(weights), str(device), str(precision), None if encoder_weights is None
                       else str(encoder_weights))


@lru_cache(maxsize=4)
def _load_model(weights: str, device: str, precision: str, encoder_weights: str | None) -> Any:
    from rewarding_dino_gym.hub.resolve import resolve_head  # heavy: huggingface_hub; import registers ids only
    from rewarding_dino_gym.model import encoders  # heavy: torch; import registers ids only
    from rewarding_dino_gym.model.reward_model import RewardModel  # heavy: torch; import registers ids only

    path = resolve_head(weights)
    if not (path / "config.json").is_file():
        raise FileNotFoundError(f"weights={weights!r} is not a model directory (no config.json); pass a directory "
                                "written by rdino train / save_pretrained, or a hub repo pushed by rdino weights push")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", encoders.SurrogateEncoderWarning)  # the model's config records surrogate=True
        return RewardModel.from_pretrained(path, device=device, encoder_weights=encoder_weights,
                                           bf16=uses_bf16(precision, encoders.resolve_device(device)))


@lru_cache(maxsize=1)
def shipped_coverage() -> dict[str, list[str]]:
    """Training tasks of each shipped head (from the registry, read once; {} when none is shipped)."""
    try:
        models = read_registry(PACKAGE_WEIGHTS)["models"]
    except FileNotFoundError:
        return {}
    return {name: list(e["tasks"]) for name, e in models.items()}


def coverage_note(task: str) -> str:
    """One sentence: which shipped heads were trained on ``task``, or that none was."""
    heads = [name for name, tasks in shipped_coverage().items() if task in tasks]
    if heads:
        return f"Shipped heads trained on {task}: {', '.join(heads)}."
    return (f"NO shipped head was trained on {task}: with the default head its potential is untrained noise; pass "
            "weights=DIR (a head trained on this task: rdino collect/embed/train) or potential='analytic'.")


def default_prompt(task: str | TaskSpec) -> str:
    """The task's first prompt (:func:`~.tasks.get_task`); a Meta-World task outside the catalogue has its name in
    words ("bin picking").

    No head knows a task outside the catalogue, so that prompt only lets the id be made; it warns when used
    (:func:`~rewarding_dino_gym.shaping.pbrs.warn_outside_training`).
    """
    return get_task(task).prompts[0]


class SparseSuccessReward(gym.Wrapper, gym.utils.RecordConstructorArgs):
    """Reward = the binary success (``info["success"]``: Meta-World's, pick-cube's, or a task spec's success test);
    the env's reward stays in ``info["original_env_rew"]``.

    Example:
        >>> import gymnasium as gym, rewarding_dino_gym  # doctest: +SKIP
        >>> env = gym.make("RewardingDINO/window-close-sparse-v3")  # doctest: +SKIP
    """

    def __init__(self, env: gym.Env) -> None:
        gym.utils.RecordConstructorArgs.__init__(self)  # so env.spec.make() remakes the chain, as gymnasium's do
        super().__init__(env)

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["original_env_rew"] = float(reward)
        return obs, float(info["success"]), terminated, truncated, info


def model_for_task(task: str | TaskSpec, weights: str | os.PathLike | None = None, device: str = "cpu",
                   precision: str = "auto", encoder_weights: str | None = None) -> Any:
    """The reward model to shape ``task`` with (``weights``, else :func:`default_weights`), loaded once per process.

    Warns once when ``task`` is outside the model's training tasks; with the default head the warning also says
    whether any shipped head covers the task (:func:`coverage_note`). The single-env ids, the vector examples and
    any user script that picks a head for a task share this.
    """
    from rewarding_dino_gym.shaping.pbrs import warn_outside_training  # heavy: torch, MuJoCo; import registers ids only

    task = get_task(task).name
    model = load_model(str(weights or default_weights()), device, precision, encoder_weights)
    default_head = weights is None and not os.environ.get(HEAD_WEIGHTS_ENV_VAR)
    warn_outside_training(model, task=task, note=coverage_note(task) if default_head else None)
    return model


def make_shaped(task: str | TaskSpec, weights: str | os.PathLike | None = None, prompt: str | None = None,
                potential: str = "model", gamma: float = DEFAULT_GAMMA, scale: float = DEFAULT_SCALE,
                base_reward: BaseReward = DEFAULT_BASE_REWARD, seed: int | None = None, device: str = "cpu",
                precision: str = "auto", encoder_weights: str | None = None, **env_kwargs: Any) -> gym.Env:
    """``task`` (a name or a :class:`~.task_spec.TaskSpec`) with success reward + PBRS; ``potential="analytic"``:
    the oracle potential.

    Shaping defaults (``gamma``, ``scale``, ``base_reward``) are :mod:`.defaults`', shared by every wrapper; scale
    10 is the one at which shaping solved window-close-v3 with PPO. ``seed`` fixes the env's randomness at make
    (None: Meta-World's seed-0 variants drawn from fresh entropy, so unseeded resets differ between envs, as
    gymnasium's do); ``reset(seed=s)`` reseeds it, so the layout follows ``s``.
    ``precision``: the encoder's (``auto``: bf16 autocast where the device runs it natively, else fp32).
    ``weights``: a model directory, a shipped head's folder, or a hub repo (``user/repo``: :mod:`.hub`);
    ``encoder_weights``: this machine's copy of the head's image encoder weights (default: what the head
    recorded; the fingerprint check refuses any other weights).
    """
    from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper  # heavy: torch, MuJoCo; import registers ids only
    from rewarding_dino_gym.tasks.factory import make_task_env  # heavy: Meta-World/MuJoCo; import registers ids only

    env = make_task_env(task, seed=seed, **env_kwargs)
    if potential == "analytic":
        return PBRSRewardWrapper(env, "analytic", gamma=gamma, scale=scale, base_reward=base_reward)
    check_potential(potential)
    model = model_for_task(task, weights, device, precision, encoder_weights)
    return PBRSRewardWrapper(env, model, prompt=prompt or default_prompt(task), gamma=gamma, scale=scale,
                             base_reward=base_reward)


def check_potential(potential: str) -> None:
    if potential not in ("model", "analytic"):
        raise ValueError(f"potential must be 'model' or 'analytic', got {potential!r}")


def make_shaped_vec(task: str | TaskSpec, num_envs: int = 1, weights: str | os.PathLike | None = None,
                    prompt: str | None = None, potential: str = "model", gamma: float = DEFAULT_GAMMA,
                    scale: float = DEFAULT_SCALE, base_reward: BaseReward = DEFAULT_BASE_REWARD,
                    seed: int | None = None, device: str = "cpu", precision: str = "auto",
                    encoder_weights: str | None = None, vector_strategy: str = "sync",
                    autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
                    env_wrappers: Sequence[Callable[[gym.Env], gym.Env]] = (), context: str | None = "spawn",
                    overlap_groups: int | None = None, **env_kwargs: Any) -> gym.vector.VectorEnv:
    """``gym.make_vec`` of a shaped id: ``num_envs`` sub-envs shaped in **one** encoder pass per vector step.

    Sub-env i is the env ``gym.make(id, seed=seed + i)`` would wrap (``seed`` None: fresh entropy for each), and
    ``reset(seed=s)`` gives sub-env i seed ``s + i``, as gymnasium's vector envs do, so sub-envs differ and a fresh
    vector env reset with the same seed repeats them. Rewards equal ``num_envs`` single-env wrappers'.

    ``vector_strategy``: ``"sync"`` (``SyncVectorEnv``) or ``"async"`` (``AsyncVectorEnv``: sub-envs step and
    render in worker processes started with ``context``; the model stays in this process). ``autoreset_mode``:
    gymnasium's ``NEXT_STEP`` (default) or ``SAME_STEP``. ``env_wrappers``: applied to each sub-env, innermost
    first (gymnasium's ``make_vec(wrappers=...)`` and ``vector_kwargs`` only exist for ``vectorization_mode=
    "sync"/"async"``, which vectorise single shaped envs: one encoder pass per sub-env). ``potential="analytic"``
    has no encoder to batch; its sub-envs are single analytic wrappers. ``overlap_groups`` (async only): encode
    groups of sub-envs while later ones step (``PBRSVectorWrapper``; off by default, slower on 2 cores).
    """
    from rewarding_dino_gym.shaping import gym_vector  # heavy: torch, MuJoCo; import registers ids only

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
    from rewarding_dino_gym.tasks.factory import make_task_env  # heavy: Meta-World/MuJoCo; import registers ids only

    model = model_for_task(task, weights, device, precision, encoder_weights)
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


def make_sparse(task: str | TaskSpec, seed: int | None = None, **env_kwargs: Any) -> gym.Env:
    """``task`` with the binary success as its reward (the sparse baseline); seeded as :func:`make_shaped`."""
    from rewarding_dino_gym.tasks.factory import make_task_env  # heavy: Meta-World/MuJoCo; import registers ids only

    return SparseSuccessReward(make_task_env(task, seed=seed, **env_kwargs))


def make_dense(task: str | TaskSpec, seed: int | None = None, **env_kwargs: Any) -> gym.Env:
    """``task`` with its analytic dense reward (the dense baseline: a task spec's label), seeded as
    :func:`make_shaped`.

    Unlike a raw ``gym.make("Meta-World/MT1")``, ``reset(seed=s)`` reseeds the layout and no inner
    ``RecordEpisodeStatistics`` is left (a user's own one records this env's return).
    """
    from rewarding_dino_gym.tasks.factory import make_task_env  # heavy: Meta-World/MuJoCo; import registers ids only

    return make_task_env(task, seed=seed, label_reward=True, **env_kwargs)


def episode_steps(task: str | TaskSpec) -> int | None:
    """The ``max_episode_steps`` the ids of ``task`` are registered with: the episode length of the gymnasium
    ``TimeLimit`` its env would carry inside (Meta-World's 500, the plain pick-cube id's, a user's gymnasium id's,
    or ``env_kwargs["max_episode_steps"]``). None: no such inner limit is known (a user's own factory, whose env
    ends its episodes itself); those ids keep whatever the factory returns.

    Known without building the env (registering an id must not import Meta-World).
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
    (:data:`_MAKE_WRAPPERS`; the inner ``TimeLimit`` too where the id is registered with its limit,
    :func:`episode_steps`), and with no spec cached, so ``env.spec`` derives from the registered spec that make
    sets on ``env.unwrapped``.

    Why: an inner ``gym.make`` (Meta-World's) computes and caches ``env.spec`` in every wrapper it passes, so
    ``gym.make(id).spec`` was Meta-World's ``Meta-World/MT1`` spec, and ``gym.make(env.spec)`` rebuilt its
    wrappers (``RecordEpisodeStatistics``, a second ``TimeLimit``) around a raw MT1 env.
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
    """``gym.make`` entry point of the sparse ids: :func:`make_sparse`, :func:`as_registered`."""
    return as_registered(make_sparse(task, **kwargs), task)


def dense_entry_point(task: str, **kwargs: Any) -> gym.Env:
    """``gym.make`` entry point of the dense ids: :func:`make_dense`, :func:`as_registered`."""
    return as_registered(make_dense(task, **kwargs), task)


class ShapedEntryPoint:
    """``gym.make`` entry point of one shaped id: :func:`make_shaped` (:func:`as_registered`), documented with the
    task's head coverage.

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
                        + (make_shaped.__doc__ or ""))

    def __call__(self, **kwargs: Any) -> gym.Env:
        return as_registered(make_shaped(**{"task": self.task, **kwargs}), self.task)

    def __repr__(self) -> str:
        return f"ShapedEntryPoint({self.task!r})"

    # env.spec is a deep copy (gymnasium copies it at every wrapper): equal by task, as string entry points are,
    # so an env's spec equals the spec of its remake
    def __eq__(self, other: object) -> bool:
        return type(other) is type(self) and isinstance(other, ShapedEntryPoint) and other.task == self.task

    def __hash__(self) -> int:
        return hash((type(self).__name__, self.task))


class ShapedVectorEntryPoint(ShapedEntryPoint):
    """``gym.make_vec`` entry point of one shaped id: :func:`make_shaped_vec` (one encoder pass per step).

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
        self.__doc__ = (f"{task}, vectorised: {coverage_note(task)}\n\n" + (make_shaped_vec.__doc__ or ""))

    def __call__(self, **kwargs: Any) -> gym.vector.VectorEnv:
        return make_shaped_vec(**{"task": self.task, **kwargs})

    def __repr__(self) -> str:
        return f"ShapedVectorEntryPoint({self.task!r})"


# pick-cube's ids (the task is not a Meta-World v3 task, so it carries its own version)
PICK_CUBE_TASK = "pick-cube"


REWARDS = ("shaped", "sparse", "dense")


def env_id(task: str, sparse: bool = False, reward: str | None = None) -> str:
    """The registered id of ``task``: ``RewardingDINO/drawer-open-v3`` / ``-sparse-v3`` / ``-dense-v3``; pick-cube's
    and a registered task's ``-v0`` ids (``RewardingDINO/lift-v0`` ...; pick-cube's dense env is
    ``RewardingDINO/FrankaPickCube-v0``).

    ``reward``: ``"shaped"`` (default), ``"sparse"`` (same as ``sparse=True``) or ``"dense"``.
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
    common = {"max_episode_steps": episode_steps(task), "disable_env_checker": True}
    gym.register(env_id(task), entry_point=ShapedEntryPoint(task), vector_entry_point=ShapedVectorEntryPoint(task),
                 **common)
    gym.register(env_id(task, sparse=True), entry_point="rewarding_dino_gym.registration:sparse_entry_point",
                 kwargs={"task": task}, **common)
    if dense:
        gym.register(env_id(task, reward="dense"), entry_point="rewarding_dino_gym.registration:dense_entry_point",
                     kwargs={"task": task}, **common)


def register_envs() -> None:
    for task in [*metaworld_v3_tasks(), PICK_CUBE_TASK]:
        if env_id(task) not in gym.registry:
            _register_ids(task, dense=task != PICK_CUBE_TASK)


def register_task(spec: TaskSpec | str | os.PathLike) -> list[str]:
    """Make a user's own task (a :class:`~.task_spec.TaskSpec` or a task file) known in this process and register
    its ids ``RewardingDINO/<name>-v0`` (shaped), ``-sparse-v0`` and ``-dense-v0`` (its label as the reward), as
    the catalogue's; returns them. Registering the same spec again is a no-op; another spec of that name is
    refused.

    Example:
        >>> import gymnasium as gym
        >>> from rewarding_dino_gym import TaskSpec, register_task
        >>> register_task(TaskSpec(name="doc-reach", env="tests.fake_envs:PointMassEnv", seed_kwarg=None,
        ...                        prompts=("reach the green ball",), cameras=("gripperPOV", "corner")))
        ['RewardingDINO/doc-reach-v0', 'RewardingDINO/doc-reach-sparse-v0', 'RewardingDINO/doc-reach-dense-v0']
        >>> env = gym.make("RewardingDINO/doc-reach-sparse-v0", seed=0)
    """
    spec = spec if isinstance(spec, TaskSpec) else TaskSpec.from_file(spec)
    if is_builtin(spec.name):
        raise ValueError(f"{spec.name!r} is a catalogue/Meta-World task, registered already; name your task otherwise")
    add_task(spec)
    if env_id(spec.name) not in gym.registry:
        _register_ids(spec.name)
    return [env_id(spec.name, reward=r) for r in REWARDS]


def register_head_tasks(weights: str | os.PathLike, trust_remote_code: bool = False) -> list[str]:
    """Register every user task a head recorded (``config.json``'s ``training.task_specs``): its ids then make
    the env it was trained on. Returns the shaped ids.

    A recorded spec names code (its env factory, success test ...). Unless ``trust_remote_code``, only this
    package's own task modules and registered gymnasium ids are accepted: a spec naming anything else is refused
    (:class:`~.trust.UntrustedCodeError`) before anything is imported or registered.
    """
    from rewarding_dino_gym.hub.resolve import resolve_head  # heavy: huggingface_hub; import registers ids only

    path = resolve_head(str(weights)) / "config.json"
    if not path.is_file():
        raise FileNotFoundError(f"weights={str(weights)!r} is not a model directory (no config.json)")
    recorded = json.loads(path.read_text()).get("training", {}).get("task_specs", {})
    origin = f"the head {str(weights)!r} (config.json, training.task_specs)"
    specs = [TaskSpec.from_record(d, origin, trust_remote_code) for d in recorded.values()]
    for spec in specs:
        spec.check_trusted()  # all refused before any is registered
    return [register_task(spec)[0] for spec in specs]


make_shaped_vector = renamed("rewarding_dino_gym.registration.make_shaped_vector", make_shaped_vec,
                             "rewarding_dino_gym.make_shaped_vec")
