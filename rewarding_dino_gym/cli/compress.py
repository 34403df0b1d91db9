"""``rdino compress``: :func:`rewarding_dino_gym.features.compress.compress`, flags from :class:`CompressConfig`."""

from __future__ import annotations

import argparse

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.features.compress import CompressConfig, compress


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino compress``'s arguments: one per :class:`CompressConfig` field, ``features`` positional.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, CompressConfig, positional=("features",))


def run(args: argparse.Namespace) -> int:
    """Run ``rdino compress``: write the compressed cache, then print what it kept.

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status.
    """
    cache = compress(config_from_args(CompressConfig, args))
    c = cache.meta["compression"]
    print(f"compressed cache {cache.root}: {c['k']} of {c['full_dim']} dims per token, slots {c['slots']}, "
          f"explained variance {c['explained_variance']}; train on it with rdino train {cache.root} (the saved "
          "head is folded back to full tokens)")
    return 0
