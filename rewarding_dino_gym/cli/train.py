"""``rdino train``: :func:`rewarding_dino_gym.training.loop.train`, its flags from :class:`TrainConfig`."""

from __future__ import annotations

import argparse

from rewarding_dino_gym.cli.config import add_config_arguments
from rewarding_dino_gym.cli.config import config_from_args as _config_from_args
from rewarding_dino_gym.training.ddp import launched_by_torchrun
from rewarding_dino_gym.training.loop import TrainConfig, train
from rewarding_dino_gym.training.presets import preset


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino train``'s arguments: one per :class:`TrainConfig` field (``metadata`` aside), ``features``
    positional, and ``--in-ram``.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, TrainConfig, positional=("features",), skip=("metadata",))
    p.add_argument("--in-ram", action="store_true", help="same as --token-storage resident")


def config_from_args(args: argparse.Namespace) -> TrainConfig:
    """The config the flags name.

    Args:
        args: the parsed flags.

    Returns:
        The run's config: a named ``--preset`` also supplies its tasks unless ``--tasks`` is given, and
        ``--in-ram`` means ``--token-storage resident``.

    Raises:
        ValueError: an unknown preset, or a config that does not hold together (the config's own checks).

    Example:
        >>> p = argparse.ArgumentParser()
        >>> add_arguments(p)
        >>> c = config_from_args(p.parse_args(["runs/features", "--out", "runs/head", "--preset", "cpu-quick"]))
        >>> c.tasks, c.epochs
        (('drawer-open-v3', 'door-open-v3', 'button-press-topdown-v3'), 16)
    """
    tasks = tuple(args.tasks) if args.tasks else (preset(args.preset).tasks if args.preset else None)
    return _config_from_args(TrainConfig, args, tasks=tasks,
                             token_storage="resident" if args.in_ram else args.token_storage)


def run(args: argparse.Namespace) -> int:
    """Run ``rdino train`` (every rank under torchrun) and print the best validation accuracy (rank 0).

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status.
    """
    result = train(config_from_args(args))
    if not launched_by_torchrun().is_main:
        return 0
    acc = "-" if result.best_val_accuracy is None else f"{result.best_val_accuracy:.4f}"
    print(f"best validation pairwise accuracy {acc}; model in {result.out / 'best'}")
    return 0
