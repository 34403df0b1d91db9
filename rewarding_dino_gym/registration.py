"""Gymnasium ids: ``RewardingDINO/<task>-v3`` (success + learned-potential shaping) and
``RewardingDINO/<task>-sparse-v3`` (success only, the sparse baseline) for every Meta-World v3 task; for the
pick-cube Franka task ``RewardingDINO/pick-cube-v0`` / ``RewardingDINO/pick-cube-sparse-v0`` and the plain env
``RewardingDINO/FrankaPickCube-v0`` (its own dense reward, like a Meta-World env's).

Each shaped id's entry point carries a docstring saying which shipped head covers its task
(``gym.spec(id).entry_point.__doc__``); ids no shipped head covers also warn when made with the default head.

``import rewarding_dino_gym`` registers them (cheaply: no Meta-World or torch import until ``gym.make``);
``gym.make("rewarding_dino_gym:RewardingDINO/drawer-open-v3")`` works without the import.
"""

from __future__ import annotations

import json
import os
from functools import lru_cache
from importlib import resources
from pathlib import Path
from typing import Any

import gymnasium as gym

NAMESPACE = "RewardingDINO"
WEIGHTS_ENV_VAR = "RDINO_WEIGHTS"
# The shipped heads travel inside the package: in a checkout ``rewarding_dino_gym/weights`` is a link to the
# repository's ``weights/`` (the source of truth), which setuptools copies into the wheel as package data.
PACKAGE_WEIGHTS = Path(__file__).parent / "weights"
REPO_WEIGHTS = PACKAGE_WEIGHTS  # the same folder seen from a checkout


def metaworld_v3_tasks() -> list[str]:
    doc = json.loads(resources.files("rewarding_dino_gym").joinpath("data/tasks.json").read_text())
    return list(doc["metaworld_v3_tasks"])


def default_weights() -> Path:
    """``$RDINO_WEIGHTS``, else the registry's default checkpoint shipped in the package (``rdino weights list``)."""
    if os.environ.get(WEIGHTS_ENV_VAR):
        return Path(os.environ[WEIGHTS_ENV_VAR])
    return shipped_weights()


def shipped_weights(name: str | None = None) -> Path:
    """The folder of a shipped checkpoint (default: the registry's default), from the package data."""
    registry = PACKAGE_WEIGHTS / "registry.json"
    if not registry.is_file():
        raise FileNotFoundError(f"no reward model given and none shipped ({registry} is missing; an install without "
                                "package data?): pass weights=DIR (a directory from rdino train), set "
                                f"${WEIGHTS_ENV_VAR}, or reinstall the package from its wheel")
    reg = json.loads(registry.read_text())
    name = name or reg["default"]
    if name not in reg["models"]:
        raise ValueError(f"no shipped checkpoint {name!r}; shipped: {sorted(reg['models'])}")
    return PACKAGE_WEIGHTS / reg["models"][name]["path"]


@lru_cache(maxsize=4)
def load_model(weights: str, device: str = "cpu") -> Any:
    """One RewardModel per (weights, device) per process, shared by all envs made here (inference only)."""
    import warnings

    from .encoders import SurrogateEncoderWarning
    from .model import RewardModel

    path = Path(weights)
    if not (path / "config.json").is_file():
        raise FileNotFoundError(f"weights={weights!r} is not a model directory (no config.json); pass a directory "
                                "written by rdino train / save_pretrained")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SurrogateEncoderWarning)  # the model's config records surrogate=True
        return RewardModel.from_pretrained(path, device=device)


@lru_cache(maxsize=1)
def shipped_coverage() -> dict[str, list[str]]:
    """Training tasks of each shipped head (from the registry, read once; {} when none is shipped)."""
    registry = PACKAGE_WEIGHTS / "registry.json"
    if not registry.is_file():
        return {}
    return {name: list(e["tasks"]) for name, e in json.loads(registry.read_text())["models"].items()}


def coverage_note(task: str) -> str:
    """One sentence: which shipped heads were trained on ``task``, or that none was."""
    heads = [name for name, tasks in shipped_coverage().items() if task in tasks]
    if heads:
        return f"Shipped heads trained on {task}: {', '.join(heads)}."
    return (f"NO shipped head was trained on {task}: with the default head its potential is untrained noise; pass "
            "weights=DIR (a head trained on this task: rdino collect/embed/train) or potential='analytic'.")


def default_prompt(task: str) -> str:
    """The task's first catalogue prompt; for a task outside the catalogue, its name in words ("bin picking").

    No head knows a task outside the catalogue, so that prompt only lets the id be made; it warns when used
    (:func:`~rewarding_dino_gym.shaping.warn_outside_training`).
    """
    from .tasks import catalogue

    info = catalogue().get(task)
    if info is None:
        return task.removesuffix("-v3").replace("-", " ")
    return info.prompts[0]


class SparseSuccessReward(gym.Wrapper):
    """Reward = the binary success (Meta-World or pick-cube); the env's reward stays in ``info["original_env_rew"]``.

    Example:
        >>> import gymnasium as gym, rewarding_dino_gym  # doctest: +SKIP
        >>> env = gym.make("RewardingDINO/window-close-sparse-v3")  # doctest: +SKIP
    """

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        obs, reward, terminated, truncated, info = self.env.step(action)
        info["original_env_rew"] = float(reward)
        return obs, float(info["success"]), terminated, truncated, info


def model_for_task(task: str, weights: str | os.PathLike | None = None, device: str = "cpu") -> Any:
    """The reward model to shape ``task`` with (``weights``, else :func:`default_weights`), loaded once per process.

    Warns once when ``task`` is outside the model's training tasks; with the default head the warning also says
    whether any shipped head covers the task (:func:`coverage_note`). The single-env ids, the vector examples and
    any user script that picks a head for a task share this.
    """
    from .shaping import warn_outside_training

    model = load_model(str(weights or default_weights()), device)
    default_head = weights is None and not os.environ.get(WEIGHTS_ENV_VAR)
    warn_outside_training(model, task=task, note=coverage_note(task) if default_head else None)
    return model


# The registered ids' shaping scale, from PPO on window-close-v3 (README, "A CPU result"): with the potential in
# ~[0, 1] and a success reward of 1, scale 1 solved 0/3 seeds in 250k steps (analytic potential) while scale 10
# solved 3/3 (analytic) and the learned potential solved at scale 10 too. PBRSRewardWrapper itself keeps 1.0.
DEFAULT_SCALE = 10.0


def make_shaped(task: str, weights: str | os.PathLike | None = None, prompt: str | None = None,
                potential: str = "model", gamma: float = 0.99, scale: float = DEFAULT_SCALE,
                base_reward: str = "success",
                seed: int = 0, device: str = "cpu", **env_kwargs: Any) -> gym.Env:
    """``task`` (Meta-World or pick-cube) with success reward + PBRS; ``potential="analytic"``: the oracle potential.

    ``scale`` defaults to :data:`DEFAULT_SCALE` (10), the scale at which shaping solved window-close-v3 with PPO.
    """
    from .envs import make_task_env
    from .shaping import PBRSRewardWrapper

    env = make_task_env(task, seed=seed, **env_kwargs)
    if potential == "analytic":
        return PBRSRewardWrapper(env, "analytic", gamma=gamma, scale=scale, base_reward=base_reward)
    if potential != "model":
        raise ValueError(f"potential must be 'model' or 'analytic', got {potential!r}")
    model = model_for_task(task, weights, device)
    return PBRSRewardWrapper(env, model, prompt=prompt or default_prompt(task), gamma=gamma, scale=scale,
                             base_reward=base_reward)


def make_sparse(task: str, seed: int = 0, **env_kwargs: Any) -> gym.Env:
    from .envs import make_task_env

    return SparseSuccessReward(make_task_env(task, seed=seed, **env_kwargs))


class ShapedEntryPoint:
    """``gym.make`` entry point of one shaped id: :func:`make_shaped`, documented with the task's head coverage.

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
        return make_shaped(**{"task": self.task, **kwargs})

    def __repr__(self) -> str:
        return f"ShapedEntryPoint({self.task!r})"


# pick-cube's ids (the task is not a Meta-World v3 task, so it carries its own version)
PICK_CUBE_TASK = "pick-cube"


def env_id(task: str, sparse: bool = False) -> str:
    """The registered id of ``task``: ``RewardingDINO/drawer-open-v3`` / ``-sparse-v3``, ``.../pick-cube-v0``."""
    name, version = (PICK_CUBE_TASK, "v0") if task == PICK_CUBE_TASK else (task.removesuffix("-v3"), "v3")
    return f"{NAMESPACE}/{name}-{'sparse-' if sparse else ''}{version}"


def register_envs() -> None:
    from .envs import PICK_CUBE_ENV_ID

    for task in [*metaworld_v3_tasks(), PICK_CUBE_TASK]:
        if env_id(task) in gym.registry:
            continue
        gym.register(env_id(task), entry_point=ShapedEntryPoint(task), disable_env_checker=True)
        gym.register(env_id(task, sparse=True),
                     entry_point="rewarding_dino_gym.registration:make_sparse", kwargs={"task": task},
                     disable_env_checker=True)
    if PICK_CUBE_ENV_ID not in gym.registry:
        gym.register(PICK_CUBE_ENV_ID, entry_point="rewarding_dino_gym.pick_cube.env:PickCubeEnv",
                     max_episode_steps=500)
