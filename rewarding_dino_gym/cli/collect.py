"""``rdino collect``: :func:`rewarding_dino_gym.collect.collector.collect`, its flags from :class:`CollectConfig`."""

from __future__ import annotations

import argparse
from dataclasses import replace

from rewarding_dino_gym.cli.config import add_config_arguments
from rewarding_dino_gym.cli.config import config_from_args as _config_from_args
from rewarding_dino_gym.collect.collector import CollectConfig, collect
from rewarding_dino_gym.collect.dataset import summary_text


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino collect``'s arguments: one per :class:`CollectConfig` field (``specs`` aside), and ``--size``.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, CollectConfig, skip=("specs",))
    p.add_argument("--size", type=int, default=None, help="square render resolution: sets --width and --height")


def config_from_args(args: argparse.Namespace) -> CollectConfig:
    """The config the flags name.

    Args:
        args: the parsed flags.

    Returns:
        The collection's config; ``--ray-address`` implies ``--ray``, ``--size`` sets both render sides.

    Raises:
        ValueError: an unknown task, or a config that does not hold together (the config's own checks).

    Example:
        >>> p = argparse.ArgumentParser()
        >>> add_arguments(p)
        >>> c = config_from_args(p.parse_args(["--out", "data", "--size", "64", "--ray-address", "auto"]))
        >>> c.render.width, c.render.height, c.ray
        (64, 64, True)
    """
    config = _config_from_args(CollectConfig, args, ray=args.ray or bool(args.ray_address))
    if args.size is not None:
        config.render = replace(config.render, width=args.size, height=args.size)
    return config


def run(args: argparse.Namespace) -> int:
    """Run ``rdino collect``: collect (or resume) the dataset, then print its summary.

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status.
    """
    config = config_from_args(args)  # an unknown task fails here, naming the fix (tasks.get_task)
    stats = collect(config)
    print(summary_text(config.out))
    print(f"collected {stats['collected_frames']} new frames in {stats['seconds']:.0f} s")
    return 0
