"""``rdino data``: a dataset's summary and coverage plots (:mod:`rewarding_dino_gym.collect.dataset`)."""

from __future__ import annotations

import argparse
from dataclasses import dataclass
from pathlib import Path

from rewarding_dino_gym.cli.config import add_config_arguments, config_from_args
from rewarding_dino_gym.collect.dataset import build_index, coverage_plots, summary_text


@dataclass
class DataConfig:
    """What ``rdino data`` reports on.

    Attributes:
        root: dataset directory (rdino collect --out).
        plots: where to write the coverage plots (default: ROOT/plots).
        reindex: rebuild index.npz and stats.json from the shards first (after a crash or a hand edit).
    """

    root: Path
    plots: Path | None = None
    reindex: bool = False


def add_arguments(p: argparse.ArgumentParser) -> None:
    """Add ``rdino data``'s arguments: one per :class:`DataConfig` field, ``root`` positional.

    Args:
        p: the subcommand's parser.
    """
    add_config_arguments(p, DataConfig, positional=("root",))


def run(args: argparse.Namespace) -> int:
    """Run ``rdino data``: rebuild the index when asked, print the summary and write the coverage plots.

    Args:
        args: the parsed flags.

    Returns:
        0, the exit status.
    """
    cfg = config_from_args(DataConfig, args)
    if cfg.reindex:
        build_index(cfg.root)
    print(summary_text(cfg.root))
    for path in coverage_plots(cfg.root, cfg.plots or Path(cfg.root) / "plots"):
        print(f"wrote {path}")
    return 0
