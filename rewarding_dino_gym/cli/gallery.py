"""``rdino gallery``: :func:`rewarding_dino_gym.evaluation.gallery.make_gallery`, flags from :class:`GalleryConfig`."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.evaluation.gallery import GalleryConfig, make_gallery
from rewarding_dino_gym.hub.registry import default_head
from rewarding_dino_gym.hub.resolve import resolve_head
from rewarding_dino_gym.model.reward_model import RewardModel
from rewarding_dino_gym.registration import register_head_tasks
from rewarding_dino_gym.tasks.catalogue import is_builtin


def register_user_tasks(head: str | None, tasks: Sequence[str], trust_remote_code: bool) -> None:
    """Make a head's own recorded tasks known when one of the tasks asked for is outside the catalogue.

    Args:
        head: the head (a model directory, shipped head name or hub repo); None: the default head.
        tasks: the tasks asked for; empty: the head's training tasks.
        trust_remote_code: let a recorded spec that names code outside this package import it
            (:func:`~rewarding_dino_gym.registration.register_head_tasks`).
    """
    head = str(head or default_head())
    tasks = list(tasks) or list(RewardModel.load_config(resolve_head(head)).training.tasks)
    if any(not is_builtin(t) for t in tasks):
        register_head_tasks(head, trust_remote_code=trust_remote_code)


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino gallery``'s arguments: one per :class:`GalleryConfig` field.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, GalleryConfig)


def run(args: argparse.Namespace) -> int:
    """Run ``rdino gallery``: register the head's own tasks when needed, make the gallery, say where it is.

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status.
    """
    cfg = config_from_args(GalleryConfig, args)
    register_user_tasks(cfg.head, cfg.tasks, cfg.trust_remote_code)
    states = make_gallery(cfg)
    page = cfg.page or cfg.out / "gallery.md"
    print(f"{len(states)} states of {len({s.task for s in states})} task(s): frames and sheets in {cfg.out}, "
          f"the Markdown in {page}")
    return 0
