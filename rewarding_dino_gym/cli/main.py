"""``rdino``: one subcommand per pipeline stage (collect -> embed -> train -> evaluate -> score, and quickstart).

Each subcommand is a thin layer over a stage's config dataclass and library function. Only the stage a command
names is imported (its arguments live next to it), so ``rdino --help`` imports no stage and no torch, and
``rdino collect ...`` does not load the encoders (tested).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Callable, Sequence

from rewarding_dino_gym.common.trust import UntrustedCodeError
from rewarding_dino_gym.rendering.headless_gl import use_headless_gl

use_headless_gl()

# subcommand -> (module, help). Each module defines add_arguments(parser) and run(args) -> int.
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "quickstart": ("rewarding_dino_gym.quickstart", "the whole pipeline at small scale (collect..evaluate)"),
    "smoke": ("rewarding_dino_gym.cli.smoke", "render one Meta-World frame (2 views) and score it"),
    "collect": ("rewarding_dino_gym.collect.collector", "collect multi-camera Meta-World trajectories (random + expert)"),
    "data": ("rewarding_dino_gym.collect.dataset", "summarise a dataset and write coverage plots"),
    "embed": ("rewarding_dino_gym.features.embed", "run the frozen image encoder once over a dataset into a feature cache"),
    "compress": ("rewarding_dino_gym.features.compress", "PCA-compress a feature cache (heads fold back to full tokens)"),
    "train": ("rewarding_dino_gym.training.loop", "train the reward head with the RankNet loss on a feature cache"),
    "evaluate": ("rewarding_dino_gym.evaluation.evaluate", "pairwise accuracy, Kendall tau, calibration and plots on an eval set"),
    "score": ("rewarding_dino_gym.evaluation.score", "score recorded frames/videos offline: CSV + reward-curve PNG"),
    "weights": ("rewarding_dino_gym.publish", "the shipped reward heads: list, verify checksums, path"),
}


def build_parser(commands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``rdino`` parser; only the subcommands in ``commands`` (default: all) get their arguments, so only
    their modules are imported."""
    parser = argparse.ArgumentParser(prog="rdino", description="Rewarding DINO: learned image+language rewards")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (module, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        p.set_defaults(_module=module)
        if commands is None or name in commands:
            importlib.import_module(module).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    named = [a for a in argv if a in SUBCOMMANDS][:1]  # the first subcommand named (flags may come first)
    parser = build_parser(named)
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.DEBUG if args.verbose else logging.INFO, format="%(levelname)s %(message)s")
    logging.getLogger("OpenGL").setLevel(logging.WARNING)  # "Platform import failed" noise at exit
    if not getattr(args, "command", None):
        parser.print_help()
        return 2
    run: Callable[[argparse.Namespace], int] = importlib.import_module(args._module).run
    try:
        return int(run(args) or 0)
    except (ValueError, FileNotFoundError, TypeError, UntrustedCodeError) as e:  # user errors: a message, no traceback
        if args.verbose:
            raise
        print(f"rdino {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
