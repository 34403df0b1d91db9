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
    "gallery": "pictures of what a head sees: its views of each task's states with their potential (PNGs + Markdown)",
    "episode": "an episode (a policy's rollout or recorded views) as a GIF of the views over phi and shaped reward",
    "heads": "the shipped reward heads: list, verify checksums, path, model card; publish or push a head",
}
SUBCOMMANDS: tuple[str, ...] = tuple(HELP)
# 0.2's subcommand names that 0.3 renamed: still accepted (with a note on stderr) until 0.4
RENAMED_SUBCOMMANDS: dict[str, str] = {"weights": "heads"}


def _module(name: str) -> ModuleType:
    return importlib.import_module(f"rewarding_dino_gym.cli.{name}")


def build_parser(commands: Sequence[str] | None = None) -> argparse.ArgumentParser:
    """The ``rdino`` parser.

    Args:
        commands: the subcommands that get their arguments (only their modules are imported); None: all. The
            others are listed (``rdino --help``) without arguments.

    Returns:
        The parser.

    Example:
        >>> build_parser(["data"]).parse_args(["data", "runs/data", "--reindex"]).reindex
        True
    """
    parser = argparse.ArgumentParser(prog="rdino", description="Rewarding DINO: learned image+language rewards")
    parser.add_argument("-v", "--verbose", action="store_true", help="debug logging")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in SUBCOMMANDS:
        p = sub.add_parser(name, help=HELP[name], description=HELP[name])
        if commands is None or name in commands:
            _module(name).add_arguments(p)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """The ``rdino`` command: parse, then run the subcommand named (only its module is imported).

    A user error (``ValueError``, ``FileNotFoundError``, ``TypeError``, ``UntrustedCodeError``) is one line on
    stderr and exit status 2, its traceback only with ``--verbose``. 0.2's subcommand names (``rdino weights``)
    still work, with a note on stderr.

    Args:
        argv: the arguments; None: ``sys.argv[1:]``.

    Returns:
        The exit status: the subcommand's, 2 for a user error or when no subcommand is named (the help is
        printed).

    Example:
        >>> main(["heads", "path", "rdino-surrogate-v2-s16d4-64m02-24task"])  # doctest: +ELLIPSIS
        /.../rdino-surrogate-v2-s16d4-64m02-24task
        0
    """
    argv = _renamed_subcommand(list(sys.argv[1:] if argv is None else argv))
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


def _renamed_subcommand(argv: list[str]) -> list[str]:
    """``argv`` with a 0.2 subcommand name (the first word that names a subcommand) replaced by its 0.3 name."""
    first = next((i for i, a in enumerate(argv) if a in SUBCOMMANDS or a in RENAMED_SUBCOMMANDS), None)
    if first is None or argv[first] not in RENAMED_SUBCOMMANDS:
        return argv
    new = RENAMED_SUBCOMMANDS[argv[first]]
    print(f"rdino: `rdino {argv[first]}` is deprecated and will be removed in 0.4: use `rdino {new}`", file=sys.stderr)
    return [*argv[:first], new, *argv[first + 1:]]


if __name__ == "__main__":
    sys.exit(main())
