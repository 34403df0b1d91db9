"""mkdocs hooks (mkdocs.yml ``hooks:``): the parts of the site that are generated at build time, so they cannot drift.

* figures: every PNG of the results folders (``research/results``),
  of the shipped heads (``weights/``) and of ``benchmarks/results`` is served
  under ``figures/...``; pages link ``figures/results/rl-grid/rl.png`` and never hold a copy.
* ``<!-- rdino-cli -->`` (reference/cli.md): every ``rdino`` subcommand's ``--help``, from
  :func:`rewarding_dino_gym.cli.main.build_parser`, the same parser the command runs.
* ``<!-- rdino-api -->`` (reference/api/index.md): one mkdocstrings entry per name of ``rewarding_dino_gym.__all__``
  (from ``_LAZY``, the table the package's lazy imports use).
* ``changelog.md``: ``CHANGELOG.md`` as a page; ``results/heads/NAME.md``: a shipped head's ``report.md`` as a page
  (:func:`head_report_page`: its tables made well-formed, its model line naming the head).
* test markers: ``X = 1_000_000  # tiny: 32`` lines (``tests/test_docs.py`` runs them with the small value) show
  without the ``# tiny: ...`` part, inside code fences only (:func:`strip_test_markers`).
* ``<!-- rdino-subpackage NAME -->`` (reference/api/NAME.md): the subpackage's modules, less the public names (each
  object has one primary page, or autorefs warns), which it links to on the API index instead.
* :class:`RstDocstrings`, a griffe extension (mkdocs.yml ``extensions:``): the docstrings are written in reST
  (Sphinx roles such as ``:class:`X```, ``Example:`` above doctests); it turns those into Markdown.
"""

from __future__ import annotations

import argparse
import ast
import contextlib
import io
import logging
import os
import re
from collections.abc import Callable
from pathlib import Path

import griffe
from mkdocs.structure.files import File, Files

ROOT = Path(__file__).resolve().parent.parent
log = logging.getLogger("mkdocs.hooks.rdino")
HELP_WIDTH = "90"  # argparse wraps --help at $COLUMNS - 2: fixed, so the page does not depend on the terminal,
# and 88 characters wide, as the docs' code lines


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
    """A shipped head's ``report.md`` as a page: titled by the head, its tables well-formed
    (:func:`well_formed_tables`) and its ``model: `.``` line (the report's own folder) naming the head.

    The shipped ``report.md`` files are not rewritten (``weights/registry.json`` holds their sha256 sums): reports
    written before 0.3 have a table whose ``|dr|`` header added two columns, and publishing recorded the model as
    ``.``; :mod:`rewarding_dino_gym.evaluation.report` writes neither any more.
    """
    name = report.parent.name
    lines = report.read_text().splitlines()
    title = f"# Shipped head: `{name}`"
    body = [MODEL_DOT.sub(f"- model: `{name}` (this head's folder: `rdino heads path {name}`)", line)
            for line in well_formed_tables(lines[1:])]
    note = (f"The evaluation report shipped with the head (`weights/{name}/report.md`, made by "
            "`rdino evaluate`).")
    return "\n".join([title, "", note, *body]) + "\n"


MODEL_DOT = re.compile(r"^- model: `\.`$")
UNESCAPED_BAR = re.compile(r"(?<!\\)\|")
DELIMITER_ROW = re.compile(r"^\s*\|?(\s*:?-+:?\s*\|)+\s*(:?-+:?\s*)?$")


def table_cells(line: str) -> list[str]:
    """The cells of a Markdown table row (``\\|`` is a bar inside a cell; outer bars optional)."""
    cells = UNESCAPED_BAR.split(line.strip())
    if cells and not cells[0].strip():
        cells = cells[1:]
    if cells and not cells[-1].strip():
        cells = cells[:-1]
    return [c.strip() for c in cells]


def well_formed_tables(lines: list[str]) -> list[str]:
    """``lines`` with every table's ``|dr|`` escaped in its rows, and each delimiter row rewritten to its header's
    number of columns (Python-Markdown renders a table whose delimiter row has another count as plain text)."""
    out: list[str] = []
    for line in lines:
        if line.lstrip().startswith("|"):
            line = re.sub(r"(?<!\\)\|dr(?<!\\)\|", lambda m: "\\|dr\\|", line)
        if DELIMITER_ROW.match(line) and out and out[-1].lstrip().startswith("|"):
            line = "|" + "---|" * len(table_cells(out[-1]))
        out.append(line)
    return out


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
    return strip_test_markers(SUBPACKAGE.sub(lambda m: subpackage_page(m.group(1)), markdown))


FENCE = re.compile(r"^\s*(?P<fence>`{3,}|~{3,})")
TINY_MARKER = re.compile(r"^(?P<code>[^#]*=.*?)[ \t]*# tiny: .*$")


def strip_test_markers(markdown: str) -> str:
    """``markdown`` with the docs test's ``# tiny: VALUE`` markers dropped from the lines of its code fences.

    ``TIMESTEPS = 1_000_000  # tiny: 32`` shows as ``TIMESTEPS = 1_000_000``; text outside fences (where a page
    explains the marker) is left as it is.

    Args:
        markdown: a page's Markdown.

    Returns:
        The Markdown readers see.
    """
    out, fence = [], None
    for line in markdown.split("\n"):
        m = FENCE.match(line)
        if m and fence is None:
            fence = m["fence"]
        elif m and line.strip() == m["fence"] and m["fence"][0] == fence[0] and len(m["fence"]) >= len(fence):
            fence = None
        elif fence is not None:
            line = TINY_MARKER.sub(r"\g<code>", line)
        out.append(line)
    return "\n".join(out)


ROLE = re.compile(r":(?:py:)?(?P<kind>class|func|meth|mod|attr|data|obj|exc|const|ref):`(?P<target>[^`]+)`")
ROLE_TITLE = re.compile(r"^(?P<title>.*?)\s*<(?P<target>[^<>]+)>$")  # :func:`the text <target>`
EXAMPLE_HEADER = re.compile(r"^([ \t]*)Examples?::?[ \t]*$", re.M)
ROLE_KINDS = {"mod": ("module",), "class": ("class",), "exc": ("class",)}  # other roles take any kind of object


def rst_to_markdown(text: str, resolve: Callable[[str, str], str | None] | None = None,
                    dead: Callable[[str, int], None] | None = None) -> str:
    """reST docstring idioms -> Markdown: roles -> autorefs cross-references, ``Example:`` -> ``Examples:``.

    ``:class:`~.x.Y``` becomes ``[`Y`][pkg.x.Y]`` (``~``: the last part as the text, else the target without its
    leading dots; ``:func:`text <target>``` names its own text), with the target's full path from ``resolve``.

    Args:
        text: a docstring.
        resolve: ``(role kind, target) -> full path`` of the documented object, ``""`` for a target outside the
            package (shown as code, not linked), None for a dead one. None: every role becomes code.
        dead: called with ``(role text, its offset in text)`` for each target ``resolve`` found nothing for.

    Returns:
        The Markdown docstring.
    """

    def replace(m: re.Match) -> str:
        target, title = m["target"].strip(), None
        if (titled := ROLE_TITLE.match(target)) is not None:
            title, target = titled["title"], titled["target"].strip()
        short = target.startswith("~")
        target = target.lstrip("~")
        shown = title or (target.rstrip("()").split(".")[-1] if short else target.lstrip("."))
        path = resolve(m["kind"], target) if resolve is not None else ""
        if path is None and dead is not None:
            dead(m[0], m.start())
        return f"[`{shown}`][{path}]" if path else f"`{shown}`"

    return EXAMPLE_HEADER.sub(r"\1Examples:", ROLE.sub(replace, text))


def lazy_names(root: griffe.Module) -> dict[str, str]:
    """A package's lazily imported names (``_LAZY = {"Name": ("module", "attr")}``, as rewarding_dino_gym's
    ``__init__`` holds them): name -> full path; empty without one."""
    lazy = root.members.get("_LAZY")
    if lazy is None or lazy.is_alias or getattr(lazy, "value", None) is None:
        return {}
    try:
        table = ast.literal_eval(str(lazy.value))
    except (ValueError, SyntaxError):
        return {}
    return {name: f"{module}.{attr}" for name, (module, attr) in table.items()}


class RoleResolver:
    """Resolves the targets of the reST roles in one package's docstrings to the full paths of its objects.

    A target is looked up in scopes, innermost first, like Python names: ``.x`` (and ``..x``, a level up) in the
    docstring's own module, then in its package, then in each package above up to the root (so ``.x`` is a name
    of the module, a sibling module or a name of one); a name without dots in the enclosing classes first; a full
    path (``pkg.sub.x``) as it is. Imported names (aliases) and the root's lazy names (``_LAZY``) lead to the
    object's own path, where its documentation is. A relative target no scope holds is, as in Sphinx, a suffix: the
    one object whose path ends with it (two or more: ambiguous, so dead). A full path outside the package is
    external (``""``). An object the site has no entry for (private, or without a docstring: a dataclass field, an
    undocumented constant) is linked at its nearest enclosing object that has one (the class whose ``Attributes:``
    table lists the field, the module).
    """

    def __init__(self, root: griffe.Module) -> None:
        self.root = root
        self.lazy = lazy_names(root)
        self.paths = [obj.path for obj in docstring_objects(root)]

    def lookup(self, path: str, depth: int = 0) -> griffe.Object | str | None:
        """The object at a full path, ``path`` itself when it leaves the package (an alias to another package's
        object), None when nothing is there."""
        parts = path.split(".")
        if parts[0] != self.root.name or depth > 20:
            return None
        obj: griffe.Object = self.root
        for k, part in enumerate(parts[1:], start=1):
            rest = ".".join(parts[k + 1:])
            if obj is self.root and part in self.lazy and part not in obj.members:
                return self.lookup(".".join(filter(None, [self.lazy[part], rest])), depth + 1)
            member = obj.members.get(part)
            if member is None:
                return None
            if member.is_alias:
                target = ".".join(filter(None, [member.target_path, rest]))
                inside = target.split(".")[0] == self.root.name
                return self.lookup(target, depth + 1) if inside else target
            obj = member
        return obj

    def scopes(self, obj: griffe.Object, dots: int) -> list[str]:
        """Where a target written with ``dots`` leading dots is looked for from ``obj``'s docstring."""
        module = obj if obj.is_module else obj.module
        classes = [] if dots else [p.path for p in [obj, *parents(obj)] if p.is_class]
        package = module if module.is_package or module.is_init_module else module.parent
        for _ in range(max(dots - 1, 0)):
            package = package.parent if package is not None and package.parent is not None else package
        above = [p.path for p in [package, *parents(package)] if p is not None] if package is not None else []
        return list(dict.fromkeys([*classes, module.path, *above]))

    def resolve(self, obj: griffe.Object, kind: str, target: str) -> str | None:
        """The full path of the object ``target`` names from ``obj``'s docstring; ``""``: outside the package."""
        name = target.rstrip("()")
        dots = len(name) - len(name.lstrip("."))
        name = name.lstrip(".")
        wanted = ROLE_KINDS.get(kind)
        candidates = [f"{scope}.{name}" for scope in self.scopes(obj, dots)] + ([] if dots else [name])
        for path in candidates:
            found = self.lookup(path)
            if isinstance(found, str):
                return ""
            if found is not None and (wanted is None or found.kind.value in wanted):
                return documented(found).path
        if dots:
            found = [self.lookup(path) for path in self.paths if path.endswith(f".{name}")]
            found = [f for f in found if isinstance(f, griffe.Object) and (wanted is None or f.kind.value in wanted)]
            return documented(found[0]).path if len(found) == 1 else None
        external = name.split(".")[0] != self.root.name and "." in name
        return "" if external else None


def documented(obj: griffe.Object) -> griffe.Object:
    """``obj``, or its nearest enclosing object with an entry on the site (public and with a docstring)."""
    while obj.parent is not None and (obj.docstring is None or any(p.startswith("_") for p in obj.path.split(".")[1:])):
        obj = obj.parent
    return obj


def doc_comment(attribute: griffe.Object) -> str | None:
    """The Sphinx doc-comment of a module or class attribute: the ``#:`` lines right above it, or a ``#:`` at the
    end of its line (griffe reads only docstrings, so these constants had no entry)."""
    lines = attribute.module.lines
    if not lines or attribute.lineno is None:
        return None
    above, k = [], attribute.lineno - 2
    while k >= 0 and lines[k].strip().startswith("#:"):
        above.insert(0, lines[k].strip()[2:].strip())
        k -= 1
    trailing = re.search(r"#:\s*(.+)$", lines[attribute.lineno - 1])
    text = " ".join(above) if above else (trailing.group(1).strip() if trailing else "")
    return text or None


def parents(obj: griffe.Object | None) -> list[griffe.Object]:
    """``obj``'s enclosing objects, innermost first."""
    out = []
    while obj is not None and obj.parent is not None:
        obj = obj.parent
        out.append(obj)
    return out


def docstring_objects(obj: griffe.Object) -> list[griffe.Object]:
    """``obj`` and every module, class, function and attribute defined under it (imported names excluded)."""
    out = [obj]
    for member in obj.members.values():
        if not member.is_alias and (member.is_module or member.is_class):
            out += docstring_objects(member)
        elif not member.is_alias:
            out.append(member)
    return out


class RstDocstrings(griffe.Extension):
    """Rewrites the docstrings of each package griffe loads with :func:`rst_to_markdown` (the source files stay
    as they are), its roles resolved by :class:`RoleResolver`: a role that names nothing (a dead reference) is a
    warning, which fails ``mkdocs build --strict`` (so does a link autorefs finds no entry for). Sphinx ``#:``
    doc-comments of constants become their docstrings (:func:`doc_comment`)."""

    def on_package(self, *, pkg: griffe.Module, loader: griffe.GriffeLoader | None = None, **kwargs: object) -> None:
        for obj in docstring_objects(pkg):  # first: a documented constant is a link target
            if obj.is_attribute and obj.docstring is None and (text := doc_comment(obj)) is not None:
                obj.docstring = griffe.Docstring(text, lineno=obj.lineno, endlineno=obj.lineno, parent=obj,
                                                 parser=loader.docstring_parser if loader else None,
                                                 parser_options=loader.docstring_options if loader else None)
        resolver = RoleResolver(pkg)
        for obj in docstring_objects(pkg):
            if obj.docstring is None:
                continue
            if any(p.startswith("_") and p != "__init__" for p in obj.path.split(".")):  # not on the site ("!^_")
                obj.docstring.value = rst_to_markdown(obj.docstring.value)
                continue
            docstring = obj.docstring

            def dead(role: str, offset: int, obj: griffe.Object = obj, docstring: griffe.Docstring = docstring) -> None:
                line = (docstring.lineno or 0) + docstring.value.count("\n", 0, offset)
                where = obj.filepath if isinstance(obj.filepath, Path) else obj.module.filepath
                log.warning("%s:%d: %s: dead cross-reference %s: it names nothing in %s (docs/hooks.py "
                            "RoleResolver)", _relative(where), line, obj.path, role, pkg.name)

            docstring.value = rst_to_markdown(docstring.value,
                                              lambda kind, target, obj=obj: resolver.resolve(obj, kind, target), dead)


def _relative(path: Path) -> str:
    """``path`` relative to the repository when it is inside it (the warning's file name)."""
    try:
        return Path(path).resolve().relative_to(ROOT).as_posix()
    except ValueError:
        return str(path)
