"""The task catalogue: the paper's tasks (Meta-World and pick-cube), prompts, held-out paraphrases, action repeats."""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources


@dataclass(frozen=True)
class TaskInfo:
    name: str
    split: str  # "train" or "held_out"
    prompts: tuple[str, ...]  # training prompts
    held_out_prompts: tuple[str, ...]  # paraphrases never used in training
    action_repeat: int
    suite: str = "metaworld"  # which simulator makes the env: "metaworld" or "pick_cube" (envs.make_task_env)


@lru_cache(maxsize=1)
def _tasks_json() -> dict:
    """``data/tasks.json``, read once per process: the task catalogue and Meta-World v3's task list."""
    return json.loads(resources.files("rewarding_dino_gym").joinpath("data/tasks.json").read_text())


def metaworld_v3_tasks() -> list[str]:
    """Every Meta-World v3 task name (the registered ids), without importing Meta-World."""
    return list(_tasks_json()["metaworld_v3_tasks"])


@lru_cache(maxsize=1)
def catalogue() -> dict[str, TaskInfo]:
    doc = _tasks_json()
    return {t["name"]: TaskInfo(t["name"], t["split"], tuple(t["prompts"]), tuple(t["held_out_prompts"]),
                                int(t["action_repeat"]), t.get("suite", "metaworld")) for t in doc["tasks"]}


def task_info(name: str) -> TaskInfo:
    cat = catalogue()
    if name not in cat:
        raise ValueError(f"task {name!r} is not in the catalogue; known tasks: {sorted(cat)}")
    return cat[name]


def training_tasks() -> list[str]:
    return [n for n, t in catalogue().items() if t.split == "train"]


def held_out_tasks() -> list[str]:
    return [n for n, t in catalogue().items() if t.split == "held_out"]
