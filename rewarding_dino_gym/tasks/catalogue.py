"""The task catalogue (the paper's Meta-World and pick-cube tasks, prompts, held-out paraphrases, action
repeats) as :class:`~.task_spec.TaskSpec` instances, and the tasks a user registers beside them.

:func:`get_task` is the one lookup every stage uses: a task registered in this process
(:func:`~.registration.register_task`), a catalogue task, or any other Meta-World v3 task (no prompts of its own).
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
    """Every Meta-World v3 task name (the registered ids), without importing Meta-World."""
    return list(_tasks_json()["metaworld_v3_tasks"])


def metaworld_spec(name: str, prompts: tuple[str, ...] = (), **kw: Any) -> TaskSpec:
    """The spec of Meta-World v3 task ``name`` (its env, scripted expert and TCP)."""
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
    """The paper's tasks, by name."""
    return {t["name"]: _catalogue_spec(t) for t in _tasks_json()["tasks"]}


def get_task(task: str | TaskSpec) -> TaskSpec:
    """The spec of ``task``: registered in this process, in the catalogue, or a Meta-World v3 task."""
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


def is_builtin(name: str) -> bool:
    """Whether ``name`` is a catalogue or Meta-World v3 task (one a record need not carry the spec of)."""
    return name in catalogue() or name in metaworld_v3_tasks()


def add_task(spec: TaskSpec) -> None:
    """Make ``spec`` known to :func:`get_task` in this process (use :func:`~.registration.register_task`)."""
    if is_builtin(spec.name):
        raise ValueError(f"task name {spec.name!r} is a catalogue/Meta-World task; name your task otherwise")
    if _REGISTERED.get(spec.name, spec) != spec:
        raise ValueError(f"another task named {spec.name!r} is registered in this process; pick a new name")
    _REGISTERED[spec.name] = spec  # the same spec again: its latest origin and trust (TaskSpec.trusted) stand


def registered_tasks() -> dict[str, TaskSpec]:
    """The tasks registered in this process (a copy)."""
    return dict(_REGISTERED)


def task_info(name: str | TaskSpec) -> TaskSpec:
    """A catalogue or registered task's spec; a Meta-World task outside the catalogue (no prompts of its own) is
    refused, naming the known ones."""
    if isinstance(name, str) and name not in _REGISTERED and name not in catalogue():
        raise ValueError(f"task {name!r} is not in the catalogue; known tasks: {sorted(catalogue())}")
    return get_task(name)


def training_tasks() -> list[str]:
    return [n for n, t in catalogue().items() if t.split == "train"]


def held_out_tasks() -> list[str]:
    return [n for n, t in catalogue().items() if t.split == "held_out"]
