"""mkdocs hooks (mkdocs.yml ``hooks:``): the parts of the site that are generated at build time, so they cannot drift.

* figures: every PNG of the results folders (``research/results``),
  of the shipped heads (``weights/``) and of ``benchmarks/results`` is served
  under ``figures/...``; pages link ``figures/results/rl-grid/rl.png`` and never hold a copy.
* ``<!-- rdino-cli -->`` (reference/cli.md): every ``rdino`` subcommand's ``--help``, from
  :func:`rewarding_dino_gym.cli.main.build_parser`, the same parser the command runs.
* ``<!-- rdino-api -->`` (reference/api/index.md): one mkdocstrings entry per name of ``rewarding_dino_gym.__all__``
  (from ``_LAZY``, the table the package's lazy imports use).
* ``changelog.md``: ``CHANGELOG.md`` as a page.
* ``<!-- rdino-subpackage NAME -->`` (reference/api/NAME.md): the subpackage's modules, less the public names (each
  object has one primary page, or autorefs warns), which it links to on the API index instead.
* :class:`RstDocstrings`, a griffe extension (mkdocs.yml ``extensions:``): the docstrings are written in reST
  (Sphinx roles such as ``:class:`X```, ``Example:`` above doctests); it turns those into Markdown.
"""

from __future__ import annotations

import argparse
import contextlib
import io
import logging
import os
import re
from pathlib import Path

import griffe
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
log = logging.getLogger("mkdocs.hooks.rdino")
HELP_WIDTH = "100"  # argparse wraps --help at $COLUMNS: fixed, so the page does not depend on the terminal


def results_dir() -> Path:
    """Where the committed results live."""
    return ROOT / "research" / "results"


def figure_sources() -> dict[str, Path]:
    """Served prefix -> folder whose PNGs (recursively) are served under it."""
    return {"figures/results": results_dir(), "figures/weights": ROOT / "weights",
            "figures/benchmarks": ROOT / "benchmarks" / "results"}


def on_files(files: Files, config) -> Files:
    for prefix, folder in figure_sources().items():
        for png in sorted(folder.rglob("*.png")):
            files.append(File.generated(config, f"{prefix}/{png.relative_to(folder).as_posix()}",
                                        abs_src_path=str(png)))
    files.append(File.generated(config, "changelog.md", content=(ROOT / "CHANGELOG.md").read_text()))
    for report in sorted((ROOT / "weights").glob("*/report.md")):
        files.append(File.generated(config, f"results/heads/{report.parent.name}.md",
                                    content=head_report_page(report)))
    log.info("figures served from %s", results_dir().relative_to(ROOT))
    return files


def head_report_page(report: Path) -> str:
    """A shipped head's ``report.md`` as a page: titled by the head, ``|dr|`` escaped inside its tables."""
    lines = report.read_text().splitlines()
    title = f"# Shipped head: `{report.parent.name}`"
    body = [line.replace("|dr|", "\\|dr\\|") for line in lines[1:]]
    note = (f"The evaluation report shipped with the head (`weights/{report.parent.name}/report.md`, made by "
            "`rdino evaluate`).")
    return "\n".join([title, "", note, *body]) + "\n"


def subcommand_helps(parser: argparse.ArgumentParser, prog: str = "rdino") -> list[tuple[str, str]]:
    """(command line, help text) for the parser and every subcommand, depth first."""
    out = [(prog, parser.format_help())]
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            for name, sub in action.choices.items():
                out += subcommand_helps(sub, f"{prog} {name}")
    return out


def cli_reference() -> str:
    from rewarding_dino_gym.cli.main import build_parser

    old = os.environ.get("COLUMNS")
    os.environ["COLUMNS"] = HELP_WIDTH
    try:
        with contextlib.redirect_stderr(io.StringIO()):
            parser = build_parser()
        helps = subcommand_helps(parser)
    finally:
        if old is None:
            os.environ.pop("COLUMNS", None)
        else:
            os.environ["COLUMNS"] = old
    parts = []
    for command, text in helps:
        parts.append(f"## `{command}`\n\n```text\n{text.rstrip()}\n```\n")
    return "\n".join(parts)


def api_index() -> str:
    import rewarding_dino_gym

    lines = []
    for name in rewarding_dino_gym.__all__:
        module, attr = rewarding_dino_gym._LAZY[name]
        lines.append(f"::: {module}.{attr}\n")
    return "\n".join(lines)


def public_names(subpackage: str) -> list[tuple[str, str]]:
    """(name, module path) of the names of ``__all__`` that live in ``rewarding_dino_gym.<subpackage>``."""
    import rewarding_dino_gym

    prefix = f"rewarding_dino_gym.{subpackage}."
    return [(name, module) for name, (module, _) in sorted(rewarding_dino_gym._LAZY.items())
            if module.startswith(prefix) or module == prefix[:-1]]


def subpackage_page(subpackage: str) -> str:
    names = public_names(subpackage)
    filters = ", ".join(['"!^_"'] + [f'"!^{name}$"' for name, _ in names])
    text = ""
    if names:
        links = ", ".join(f"[`{name}`][{module}.{name}]" for name, module in names)
        text = f"Its public names are documented on the [API index](index.md): {links}.\n\n"
    return (text + f"::: rewarding_dino_gym.{subpackage}\n    options:\n      show_submodules: true\n"
            f"      show_root_heading: false\n      filters: [{filters}]\n")


GENERATED = {"<!-- rdino-cli -->": cli_reference, "<!-- rdino-api -->": api_index}
SUBPACKAGE = re.compile(r"<!-- rdino-subpackage (\w+) -->")


def on_page_markdown(markdown: str, page, config, files) -> str:
    for marker, make in GENERATED.items():
        if marker in markdown:
            markdown = markdown.replace(marker, make())
    return SUBPACKAGE.sub(lambda m: subpackage_page(m.group(1)), markdown)


ROLE = re.compile(r":(?:py:)?(?:class|func|meth|mod|attr|data|obj|exc|const|ref):`~?\.*([^`]+)`")
EXAMPLE_HEADER = re.compile(r"^([ \t]*)Examples?::?[ \t]*$", re.M)


def rst_to_markdown(text: str) -> str:
    """reST docstring idioms -> Markdown: ``:class:`~.x.Y``` -> ```x.Y```, ``Example:`` -> griffe's ``Examples:``."""
    text = ROLE.sub(lambda m: f"`{m.group(1)}`", text)
    return EXAMPLE_HEADER.sub(r"\1Examples:", text)


class RstDocstrings(griffe.Extension):
    """Rewrites every docstring griffe loads with :func:`rst_to_markdown` (the source files stay as they are)."""

    def on_instance(self, *, obj, **kwargs) -> None:
        if obj.docstring is not None:
            obj.docstring.value = rst_to_markdown(obj.docstring.value)
