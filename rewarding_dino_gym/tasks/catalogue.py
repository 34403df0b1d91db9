"""The task catalogue (the paper's Meta-World and pick-cube tasks, prompts, held-out paraphrases, action
repeats) as :class:`~.spec.TaskSpec` instances, and the tasks a user registers beside them.

:func:`get_task` is the one lookup every stage uses: a task registered in this process
(:func:`~rewarding_dino_gym.registration.register_task`), a catalogue task, or any other Meta-World v3 task (no
prompts of its own).
"""

from __future__ import annotations

import json
from functools import lru_cache
from importlib import resources
from typing import Any

from rewarding_dino_gym.tasks.spec import TaskSpec

TaskInfo = TaskSpec  # the catalogue's entries were TaskInfo before every task became a TaskSpec

METAWORLD_ENV = "rewarding_dino_gym.tasks.factory:make_metaworld_env"
METAWORLD_EXPERT = "rewarding_dino_gym.tasks.factory:metaworld_expert"
PICK_CUBE_ENV = "rewarding_dino_gym.tasks.factory:make_pick_cube_env"
PICK_CUBE_EXPERT = "rewarding_dino_gym.tasks.pick_cube:PickCubeExpert"

# tasks registered in this process (registration.register_task), looked up before the catalogue
_REGISTERED: dict[str, TaskSpec] = {}


@lru_cache(maxsize=1)
def _tasks_json() -> dict:
    """``tasks/catalogue.json``, read once per process: the task catalogue and Meta-World v3's task list."""
    return json.loads(resources.files("rewarding_dino_gym.tasks").joinpath("catalogue.json").read_text())


def metaworld_v3_tasks() -> list[str]:
    """Every Meta-World v3 task name (the registered ids), without importing Meta-World.

    Returns:
        The task names (``"assembly-v3"``, ...), from ``tasks/catalogue.json``.

    Example:
        >>> len(metaworld_v3_tasks()), "drawer-open-v3" in metaworld_v3_tasks()
        (50, True)
    """
    return list(_tasks_json()["metaworld_v3_tasks"])


def metaworld_spec(name: str, prompts: tuple[str, ...] = (), **kw: Any) -> TaskSpec:
    """The spec of Meta-World v3 task ``name`` (its env, scripted expert and TCP).

    Args:
        name: the task (``"drawer-open-v3"``).
        prompts: its goal texts; empty: the name in words (``"drawer open"``).
        **kw: further :class:`~.spec.TaskSpec` fields (``split``, ``held_out_prompts``, ``action_repeat``).

    Returns:
        The spec.

    Example:
        >>> metaworld_spec("bin-picking-v3").prompts
        ('bin picking',)
    """
    return TaskSpec(name=name, env=METAWORLD_ENV, env_kwargs={"task": name},
                    prompts=prompts or (name.removesuffix("-v3").replace("-", " "),), expert=METAWORLD_EXPERT,
                    expert_kwargs={"task": name}, suite="metaworld", **kw)


def _catalogue_spec(t: dict[str, Any]) -> TaskSpec:
    kw = {"split": t["split"], "held_out_prompts": tuple(t["held_out_prompts"]),
          "action_repeat": int(t["action_repeat"])}
    if t.get("suite", "metaworld") == "metaworld":
        return metaworld_spec(t["name"], tuple(t["prompts"]), **kw)
    return TaskSpec(name=t["name"], env=PICK_CUBE_ENV, prompts=tuple(t["prompts"]), expert=PICK_CUBE_EXPERT,
                    suite=t["suite"], **kw)


@lru_cache(maxsize=1)
def catalogue() -> dict[str, TaskSpec]:
    """The paper's tasks, by name (read once per process).

    Returns:
        Task name -> spec: the paper's Meta-World training and held-out tasks and pick-cube.
    """
    return {t["name"]: _catalogue_spec(t) for t in _tasks_json()["tasks"]}


def get_task(task: str | TaskSpec) -> TaskSpec:
    """The spec of ``task``: registered in this process, in the catalogue, or a Meta-World v3 task.

    Args:
        task: a task name, or a spec (returned as it is).

    Returns:
        The spec.

    Raises:
        ValueError: no task of that name.

    Example:
        >>> from rewarding_dino_gym import get_task
        >>> spec = get_task("drawer-open-v3")
        >>> spec.prompts[0], spec.suite, spec.split
        ('open the drawer', 'metaworld', 'train')
    """
    if isinstance(task, TaskSpec):
        return task
    if task in _REGISTERED:
        return _REGISTERED[task]
    cat = catalogue()
    if task in cat:
        return cat[task]
    if task in metaworld_v3_tasks():
        return metaworld_spec(task)
    raise ValueError(f"unknown task {task!r}: give a Meta-World v3 task (e.g. drawer-open-v3), pick-cube, or your own "
                     "env's TaskSpec (a task file: rdino collect --task-file FILE; in Python: "
                     "rewarding_dino_gym.register_task(spec))")


def default_prompt(task: str | TaskSpec) -> str:
    """The task's first prompt (:func:`get_task`); a Meta-World task outside the catalogue has its name in words
    ("bin picking").

    No head knows a task outside the catalogue, so that prompt only lets the id be made; it warns when used
    (:func:`~rewarding_dino_gym.shaping.pbrs.warn_outside_training`).

    Args:
        task: a task name or spec.

    Returns:
        The prompt.

    Raises:
        ValueError: an unknown task.
    """
    return get_task(task).prompts[0]


def is_builtin(name: str) -> bool:
    """Whether ``name`` is a catalogue or Meta-World v3 task (one a record need not carry the spec of).

    Args:
        name: a task name.

    Returns:
        True for a built-in task.
    """
    return name in catalogue() or name in metaworld_v3_tasks()


def add_task(spec: TaskSpec) -> None:
    """Make ``spec`` known to :func:`get_task` in this process (use
    :func:`~rewarding_dino_gym.registration.register_task`, which also registers its ids).

    Args:
        spec: the task.

    Raises:
        ValueError: its name is a built-in task's, or another spec of that name is registered.
    """
    if is_builtin(spec.name):
        raise ValueError(f"task name {spec.name!r} is a catalogue/Meta-World task; name your task otherwise")
    if _REGISTERED.get(spec.name, spec) != spec:
        raise ValueError(f"another task named {spec.name!r} is registered in this process; pick a new name")
    _REGISTERED[spec.name] = spec  # the same spec again: its latest origin and trust (TaskSpec.trusted) stand


def registered_tasks() -> dict[str, TaskSpec]:
    """The tasks registered in this process.

    Returns:
        Task name -> spec (a copy).
    """
    return dict(_REGISTERED)


def task_info(name: str | TaskSpec) -> TaskSpec:
    """A catalogue or registered task's spec; a Meta-World task outside the catalogue (no prompts of its own) is
    refused, naming the known ones.

    Args:
        name: a task name or spec.

    Returns:
        The spec.

    Raises:
        ValueError: the task is neither in the catalogue nor registered.
    """
    if isinstance(name, str) and name not in _REGISTERED and name not in catalogue():
        raise ValueError(f"task {name!r} is not in the catalogue; known tasks: {sorted(catalogue())}")
    return get_task(name)


def training_tasks() -> list[str]:
    """The catalogue's training tasks (``split="train"``).

    Returns:
        Their names, in catalogue order.
    """
    return [n for n, t in catalogue().items() if t.split == "train"]


def held_out_tasks() -> list[str]:
    """The catalogue's held-out tasks (``split="held_out"``: never trained on).

    Returns:
        Their names, in catalogue order.
    """
    return [n for n, t in catalogue().items() if t.split == "held_out"]
