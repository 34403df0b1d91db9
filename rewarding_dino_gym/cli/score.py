"""``rdino score``: :func:`rewarding_dino_gym.evaluation.score.score_trajectory`, flags from :class:`ScoreConfig`."""

from __future__ import annotations

import argparse

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.evaluation.score import ScoreConfig, score_trajectory


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino score``'s arguments: one per :class:`ScoreConfig` field, ``model`` and ``views`` positional.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, ScoreConfig, positional=("model", "views"))


def run(args: argparse.Namespace) -> int:
    """Run ``rdino score``: score the recorded frames (CSV and reward-curve PNG) and print their range.

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status.
    """
    cfg = config_from_args(ScoreConfig, args)
    scores = score_trajectory(cfg)
    print(f"scored {len(scores)} frames: min {scores.min():.3f} max {scores.max():.3f}; wrote {cfg.out} and "
          f"{cfg.out.with_suffix('.png')}")
    return 0
