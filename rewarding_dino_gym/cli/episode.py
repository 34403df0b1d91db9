"""``rdino episode``: :func:`rewarding_dino_gym.evaluation.episode_video.animate_episode`, flags from
:class:`EpisodeConfig`."""

from __future__ import annotations

import argparse

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.cli.gallery import register_user_tasks
from rewarding_dino_gym.evaluation.episode_video import EpisodeConfig, animate_episode


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino episode``'s arguments: one per :class:`EpisodeConfig` field.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, EpisodeConfig)


def run(args: argparse.Namespace) -> int:
    """Run ``rdino episode``: register the head's own task when rolling one out, write the animation and its
    CSV, and print the episode's phi range and shaped return.

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status.
    """
    cfg = config_from_args(EpisodeConfig, args)
    if cfg.task is not None and not cfg.views:
        register_user_tasks(cfg.head, [cfg.task], cfg.trust_remote_code)
    episode, _ = animate_episode(cfg)
    print(f"{len(episode.phi)} states: phi {episode.phi.min():.3f}..{episode.phi.max():.3f}, shaped return "
          f"{episode.reward.sum():.3f}; wrote {cfg.out} and {cfg.out.with_suffix('.csv')}")
    return 0
