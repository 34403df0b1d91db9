"""``rdino collect``: :func:`rewarding_dino_gym.collect.collector.collect`, its flags from :class:`CollectConfig`."""

from __future__ import annotations

import argparse
from dataclasses import replace

from rewarding_dino_gym.cli.config import add_config_arguments
from rewarding_dino_gym.cli.config import config_from_args as _config_from_args
from rewarding_dino_gym.collect.collector import CollectConfig, collect
from rewarding_dino_gym.collect.dataset import summary_text


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, CollectConfig, skip=("specs",))
    p.add_argument("--size", type=int, default=None, help="square render resolution: sets --width and --height")


def config_from_args(args: argparse.Namespace) -> CollectConfig:
    """The flags' config; ``--ray-address`` implies ``--ray``, ``--size`` sets both render sides."""
    config = _config_from_args(CollectConfig, args, ray=args.ray or bool(args.ray_address))
    if args.size is not None:
        config.render = replace(config.render, width=args.size, height=args.size)
    return config


def run(args: argparse.Namespace) -> int:
    config = config_from_args(args)  # an unknown task fails here, naming the fix (tasks.get_task)
    stats = collect(config)
    print(summary_text(config.out))
    print(f"collected {stats['collected_frames']} new frames in {stats['seconds']:.0f} s")
    return 0
