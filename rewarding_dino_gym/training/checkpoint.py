"""Checkpoints of ``rdino train``: what a resumed run must share with its predecessor, saving and restoring.

``best/`` and ``last/`` are ordinary model directories (a compressed-cache run saves its head folded back to full
tokens, see :mod:`rewarding_dino_gym.features.compress`); ``trainer_state.pt`` holds the optimizer, the history
(with per-batch losses) and, for compressed runs, the k-dim training head; ``metrics.csv`` is rewritten from the
history.
"""

from __future__ import annotations

import csv
import json
import logging
from dataclasses import fields
from typing import Any

import torch
from safetensors.torch import load_file

from rewarding_dino_gym.model.reward_model import HEAD_NAME, RewardModel

log = logging.getLogger("rewarding_dino_gym.training.loop")



def resume_keys(config: Any) -> tuple[str, ...]:
    """The settings a resumed run must share (the config's fields marked ``resume`` in their metadata).

    Args:
        config: a training config (a dataclass: ``TrainConfig``).

    Returns:
        The field names.
    """
    return tuple(f.name for f in fields(config) if f.metadata.get("resume"))


def resolved_recipe(config: Any, s: Any) -> dict[str, Any]:
    """What a resumed run must share with the run it continues (tasks and second views as resolved).

    Args:
        config: the training config.
        s: the training loop's set-up (its ``model.config.training`` holds the resolved tasks and views).

    Returns:
        :func:`resume_keys` -> value (sequences as lists), as ``train_config.json`` records it.
    """
    d = {**config.to_dict(), "tasks": s.model.config.training.tasks,
         "second_views": s.model.config.training.second_view_choices}
    return {k: list(d[k]) if isinstance(d[k], (list, tuple)) else d[k] for k in resume_keys(config)}


def check_same_recipe(config: Any, s: Any) -> None:
    """Refuse to resume a run with another recipe: its epochs would silently mix two trainings.

    Args:
        config: the training config (``config.out``: the run's folder).
        s: the training loop's set-up.

    Raises:
        ValueError: the saved run's recipe differs (the message lists the settings).
    """
    path = config.out / "train_config.json"
    saved = json.loads(path.read_text()).get("resolved_recipe") if path.is_file() else None
    if saved is None:
        return
    now = resolved_recipe(config, s)
    defaults = {"task_partitions": 1}  # keys newer than some saved runs
    keys = resume_keys(config)
    was = {k: saved.get(k, defaults.get(k)) for k in keys}
    differ = {k: (was[k], now[k]) for k in keys if was[k] != now[k]}
    if differ:
        text = ", ".join(f"{k}: {a!r} -> {b!r}" for k, (a, b) in differ.items())
        raise ValueError(f"{config.out} holds a run with another recipe ({text}); resuming would mix the two. Use "
                         "a new --out, --no-resume to start over there, or the run's own settings")


def restore(config: Any, s: Any, optimizer: Any) -> list[dict[str, Any]]:
    """Resume a run from ``config.out``: the training head and optimizer state, and the history.

    Args:
        config: the training config (nothing is restored unless ``config.resume`` and a ``trainer_state.pt``).
        s: the training loop's set-up (its training head is loaded in place).
        optimizer: loaded in place.

    Returns:
        The saved epochs' history ([]: nothing to resume).

    Raises:
        ValueError: the saved run has another recipe or another encoder.
    """
    state_path = config.out / "trainer_state.pt"
    if not (config.resume and state_path.is_file()):
        return []
    check_same_recipe(config, s)
    saved = RewardModel.load_config(config.out / "last")
    if saved.encoder_fingerprint != s.model.config.encoder_fingerprint:
        raise ValueError(f"{config.out} holds a run on encoder {saved.encoder_fingerprint}, this cache is "
                         f"{s.model.config.encoder_fingerprint}; use a new --out")
    state = torch.load(state_path, weights_only=True)
    # the training head (k-dim on a compressed cache) is in the state; runs saved before it was, for a full cache,
    # restore it from last/ (the same head)
    s.trained.head.load_state_dict(state["train_head"] if "train_head" in state
                                   else load_file(str(config.out / "last" / HEAD_NAME)))
    optimizer.load_state_dict(state["optimizer"])
    history = json.loads(state["history"])
    log.info("resuming %s after epoch %d", config.out, history[-1]["epoch"] if history else 0)
    return history


def save_checkpoint(config: Any, s: Any, optimizer: Any, history: list[dict[str, Any]], best: bool) -> None:
    """Write ``last/`` (and ``best/``), ``trainer_state.pt`` (atomically) and ``metrics.csv`` into ``config.out``.

    Args:
        config: the training config.
        s: the training loop's set-up (its model, and the training head, folded back when compressed).
        optimizer: its state is saved.
        history: every epoch so far (the last one's summary goes into the model's metadata).
        best: this epoch is the best so far: also write ``best/``.
    """
    # per-batch losses live in trainer_state.pt, not in the config.json that ships with a head
    s.model.config.metadata["history_tail"] = {k: v for k, v in history[-1].items() if k != "losses"}
    deployable = (RewardModel(s.model.config, s.model.image_encoder, s.trained.deployable())
                  if s.trained.compressed else s.model)
    deployable.save_pretrained(config.out / "last")
    if best:
        deployable.save_pretrained(config.out / "best")
    tmp = config.out / "trainer_state.tmp.pt"
    state = {"optimizer": optimizer.state_dict(), "history": json.dumps(history),
             "train_head": s.trained.head.state_dict()}
    torch.save(state, tmp)
    tmp.replace(config.out / "trainer_state.pt")
    with open(config.out / "metrics.csv", "w", newline="") as f:  # rewritten from history: never duplicated rows
        w = csv.DictWriter(f, fieldnames=[k for k in history[0] if k != "losses"])
        w.writeheader()
        w.writerows({k: v for k, v in h.items() if k != "losses"} for h in history)
