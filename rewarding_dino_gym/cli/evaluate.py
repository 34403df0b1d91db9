"""``rdino evaluate``: :func:`rewarding_dino_gym.evaluation.evaluate.evaluate`, flags from :class:`EvalConfig`."""

from __future__ import annotations

import argparse

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.evaluation.evaluate import EvalConfig, evaluate


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino evaluate``'s arguments: one per :class:`EvalConfig` field, ``model`` and ``dataset``
    positional.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, EvalConfig, positional=("model", "dataset"))


def run(args: argparse.Namespace) -> int:
    """Run ``rdino evaluate`` and print its ``report.md``.

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status (1 for an empty report).
    """
    report = evaluate(config_from_args(EvalConfig, args))
    print((args.out / "report.md").read_text())
    return 0 if report else 1
