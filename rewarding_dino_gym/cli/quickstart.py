"""``rdino quickstart``: :func:`rewarding_dino_gym.quickstart.run_quickstart`, flags from
:class:`QuickstartConfig`."""

from __future__ import annotations

import argparse

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.quickstart import QuickstartConfig, run_quickstart


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_config_arguments(p, QuickstartConfig)


def run(args: argparse.Namespace) -> int:
    c = config_from_args(QuickstartConfig, args)
    run_quickstart(c.out, c.preset, c.weights, c.workers, c.epochs, c.dry_run, precision=c.precision)
    return 0
