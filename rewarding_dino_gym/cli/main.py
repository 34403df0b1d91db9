"""``rdino``: one subcommand per pipeline stage (collect -> embed -> train -> evaluate -> score, and quickstart).

Each subcommand is a thin layer over a stage's config dataclass and library function. Only the stage a command
names is imported (its arguments live in that command's module, ``rewarding_dino_gym.cli.<name>``), so
``rdino --help`` imports no stage and no torch, and
``rdino collect ...`` does not load the encoders (tested).
"""

from __future__ import annotations

import argparse
import importlib
import logging
import sys
from collections.abc import Callable, Sequence
from types import ModuleType

from rewarding_dino_gym.common.trust import UntrustedCodeError
from rewarding_dino_gym.rendering.headless_gl import use_headless_gl

use_headless_gl()

# subcommand -> its one-line help, in pipeline order; the subcommand's module is rewarding_dino_gym.cli.<name>, which
# defines add_arguments(parser) (generated from the stage's config dataclass) and run(args) -> int. The help is
# written here so that `rdino --help` imports no stage module (and no torch).
HELP: dict[str, str] = {
    "quickstart": "the whole pipeline at small scale (collect..evaluate)",
    "smoke": "render one task state from a model's views and score it",
    "collect": "collect multi-camera trajectories (random, expert and saved-policy episodes) into a dataset",
    "data": "summarise a dataset and write coverage plots",
    "embed": "run the frozen image encoder once over a dataset into a feature cache",
    "compress": "PCA-compress a feature cache (heads fold back to full tokens)",
    "train": "train the reward head with the RankNet loss on a feature cache",
    "evaluate": "pairwise accuracy, Kendall tau, VOC, calibration and plots on an evaluation dataset",
    "score": "score recorded frames/videos offline: CSV + reward-curve PNG",
    "weights": "the shipped reward heads: list, verify checksums, path, model card; publish or push a head",
}
SUBCOMMANDS: tuple[str, ...] = tuple(HELP)


def _module(name: str) -> ModuleType:
    return importlib.import_module(f"rewarding_dino_gym.cli.{name}")


def build_parser(commands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``rdino`` parser; only the subcommands in ``commands`` (default: all) get their arguments, so only
    their modules are imported."""
    parser = argparse.ArgumentParser(prog="rdino", description="Rewarding DINO: learned image+language rewards")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        p = sub.add_parser(name, help=HELP[name], description=HELP[name])
        if commands is None or name in commands:
            _module(name).add_arguments(p)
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
    run: Callable[[argparse.Namespace], int] = _module(args.command).run
    try:
        return int(run(args) or 0)
    except (ValueError, FileNotFoundError, TypeError, UntrustedCodeError) as e:  # user errors: a message, no traceback
        if args.verbose:
            raise
        print(f"rdino {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
