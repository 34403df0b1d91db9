"""The documentation runs: every code block of README.md and docs/ (see docs/contributing.md), the docstring
examples (doctest), and the docs' generated parts (docs/hooks.py) cover the code they describe.

Code blocks:

* ``python``: executed, each in a fresh ``__main__`` namespace and an empty working directory, all in one
  subprocess (the heavy imports and the reward models load once); ``X = real  # tiny: small`` lines run with the
  small value; a deprecated public name (``DeprecationWarning`` of the 0.1 names) fails the block.
* ``bash``: split into commands. ``rdino ...`` (also ``torchrun ... -m rewarding_dino_gym.cli.main ...``) is parsed
  by ``build_parser().parse_args``, and the cheap ones (:data:`CHEAP`) are executed; ``python -m research.NAME`` and
  ``python examples/NAME.py`` are parsed by the script's own argparse parser, which is stopped right after parsing;
  a command identical to a line of ``.ci/run`` (the set-up commands) is run by CI.
* ``json``: parsed.
* anything else, or a shell command none of the above covers: only with ``<!-- not run: REASON -->`` on the line
  before the fence. Marked blocks are counted, and their ``rdino`` and script commands are still parsed.

``python tests/test_docs.py`` prints how many blocks run, are parsed and are marked.
"""

from __future__ import annotations

import doctest
import importlib
import importlib.util
import inspect
import json
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import pytest

import rewarding_dino_gym

ROOT = Path(__file__).resolve().parent.parent
DOCS = ROOT / "docs"
CI = ROOT / ".ci" / "run"
MARKER = re.compile(r"^\s*<!--\s*not run:\s*(?P<reason>.*?)\s*-->\s*$")
FENCE = re.compile(r"^(?P<indent>\s*)(?P<fence>`{3,}|~{3,})(?P<lang>[\w+-]*)\s*$")
TINY = re.compile(r"^(.*?)=.*# tiny: (.*)$", re.M)
SHELL = {"bash", "sh", "shell", "console"}
SEPARATORS = {"&&", "||", ";", "|", "&"}
# rdino commands cheap enough to execute: (subcommand, first positional or None for any)
CHEAP = {("heads", "list"), ("heads", "verify"), ("heads", "card"), ("heads", "path"), ("weights", "list"),
         ("weights", "verify"), ("weights", "card"), ("weights", "path"), ("smoke", None)}
BLOCK_TIMEOUT_S = 300
DRIVER_TIMEOUT_S = 1500


def doc_files() -> list[Path]:
    return [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]


@dataclass
class Block:
    file: str
    line: int  # 1-based line of the opening fence
    lang: str
    code: str
    reason: str | None  # the not-run marker's reason, None when unmarked

    @property
    def where(self) -> str:
        return f"{self.file}:{self.line}"


def parse_blocks(path: Path, text: str | None = None) -> list[Block]:
    """The fenced blocks of a Markdown file (fences may be indented, as in lists and admonitions); ``text``: parse
    that as the file's content instead."""
    lines = (path.read_text() if text is None else text).splitlines()
    blocks, i = [], 0
    rel = path.relative_to(ROOT).as_posix()
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, fence = m["indent"], m["fence"]
        prev = next((lines[j] for j in range(i - 1, -1, -1) if lines[j].strip()), "")
        marker = MARKER.match(prev)
        body, j = [], i + 1
        while j < len(lines) and not re.match(rf"^\s*{re.escape(fence[0])}{{{len(fence)},}}\s*$", lines[j]):
            body.append(lines[j][len(indent):] if lines[j].startswith(indent) else lines[j].lstrip())
            j += 1
        assert j < len(lines), f"{rel}:{i + 1}: unclosed code fence"
        blocks.append(Block(rel, i + 1, m["lang"].lower(), "\n".join(body) + "\n",
                            marker["reason"] if marker else None))
        i = j + 1
    return blocks


def all_blocks() -> list[Block]:
    return [b for f in doc_files() for b in parse_blocks(f)]


def tiny(code: str) -> str:
    return TINY.sub(r"\1= \2", code)


def split_tokens(line: str) -> list[str]:
    lex = shlex.shlex(line, posix=True, punctuation_chars=";&|")
    lex.whitespace_split = True
    lex.commenters = "#"
    return list(lex)


def shell_commands(code: str) -> list[list[str]]:
    """A shell block's commands as argv lists (backslash continuations joined, comments dropped, split at
    ``&&``, ``;``, ``|``)."""
    commands = []
    for line in code.replace("\\\n", " ").splitlines():
        current: list[str] = []
        for token in split_tokens(line):
            if token in SEPARATORS:
                if current:
                    commands.append(current)
                current = []
            else:
                current.append(token)
        if current:
            commands.append(current)
    return commands


def ci_commands() -> list[list[str]]:
    return [split_tokens(line) for line in CI.read_text().splitlines() if line.strip() and not line.startswith("#")]


@dataclass
class Command:
    """One shell command and what the test does with it: ``rdino`` (parse; run when cheap), ``script`` (parse with
    the script's own parser), ``ci`` (a line of .ci/run) or ``unknown``."""

    argv: list[str]
    kind: str
    target: str | None = None  # the script: "module:research.x" or "path:examples/x.py"
    args: list[str] = field(default_factory=list)

    @property
    def text(self) -> str:
        return shlex.join(self.argv)


def classify(argv: list[str]) -> Command:
    if argv in ci_commands():
        return Command(argv, "ci")
    words = argv[:]
    while words and re.match(r"^[A-Za-z_][A-Za-z0-9_]*=", words[0]):  # VAR=value prefixes
        words = words[1:]
    if not words:
        return Command(argv, "unknown")
    if words[0] == "rdino":
        return Command(argv, "rdino", args=words[1:])
    if words[0] == "torchrun" and "-m" in words:
        k = words.index("-m")
        if words[k + 1:k + 2] == ["rewarding_dino_gym.cli.main"]:
            return Command(argv, "rdino", args=words[k + 2:])
    if words[0] in ("python", "python3") and len(words) > 1:
        if words[1] == "-m" and len(words) > 2:
            if words[2] == "rewarding_dino_gym.cli.main":
                return Command(argv, "rdino", args=words[3:])
            if words[2].startswith("research."):
                return Command(argv, "script", f"module:{words[2]}", words[3:])
        if re.match(r"^(examples|research)/[\w/]+\.py$", words[1]):
            return Command(argv, "script", f"path:{words[1]}", words[2:])
    return Command(argv, "unknown")


def is_cheap(args: list[str]) -> bool:
    positional = [a for a in args if not a.startswith("-")]
    if "--help" in args or "-h" in args:
        return True
    return any(positional[:1] == [sub] and (first is None or positional[1:2] == [first]) for sub, first in CHEAP)


def block_plan() -> tuple[list[dict], list[str], dict[str, int]]:
    """The driver's jobs (python blocks to run, commands to parse or run), the problems found without running
    anything, and the counts (blocks run, blocks parsed only, blocks marked)."""
    jobs: dict[tuple, dict] = {}
    problems: list[str] = []
    counts = {"run": 0, "parsed": 0, "marked": 0}
    for b in all_blocks():
        if b.reason is not None and not b.reason:
            problems.append(f"{b.where}: a not-run marker needs a reason")
        if b.lang == "python":
            if b.reason is not None:
                counts["marked"] += 1
                try:
                    compile(b.code, b.where, "exec")
                except SyntaxError as e:
                    problems.append(f"{b.where}: marked python block does not compile: {e}")
                continue
            counts["run"] += 1
            key = ("python", tiny(b.code))
            jobs.setdefault(key, {"kind": "python", "code": tiny(b.code), "where": []})["where"].append(b.where)
        elif b.lang in SHELL:
            commands = [classify(argv) for argv in shell_commands(b.code)]
            if b.reason is None:
                unknown = [c.text for c in commands if c.kind == "unknown"]
                if unknown:
                    problems.append(f"{b.where}: the test can neither run nor parse {unknown}: mark the block "
                                    "<!-- not run: REASON --> or change the command")
                executed = all(c.kind == "ci" or (c.kind == "rdino" and is_cheap(c.args)) for c in commands)
                counts["run" if executed and commands else "parsed"] += 1
            else:
                counts["marked"] += 1
            for c in commands:
                if c.kind == "rdino":
                    run = b.reason is None and is_cheap(c.args)
                    key = ("rdino", tuple(c.args), run)
                    jobs.setdefault(key, {"kind": "rdino", "args": c.args, "execute": run, "text": c.text,
                                          "where": []})["where"].append(b.where)
                elif c.kind == "script":
                    key = ("script", c.target, tuple(c.args))
                    jobs.setdefault(key, {"kind": "script", "target": c.target, "args": c.args, "text": c.text,
                                          "where": []})["where"].append(b.where)
        elif b.lang == "json":
            counts["parsed" if b.reason is None else "marked"] += 1
            try:
                json.loads(b.code)
            except json.JSONDecodeError as e:
                problems.append(f"{b.where}: json block does not parse: {e}")
        elif b.reason is not None:
            counts["marked"] += 1
        else:
            problems.append(f"{b.where}: a ```{b.lang or '(no language)'} block the test cannot run: mark it "
                            "<!-- not run: REASON -->")
    for i, job in enumerate(jobs.values()):
        job["id"] = f"{job['where'][0]}#{i}"
    return list(jobs.values()), problems, counts


JOBS, PROBLEMS, COUNTS = block_plan()


def job_id(job: dict) -> str:
    return f"{job['where'][0]}-{job['kind']}" + (f"-{job['args'][:2]}" if job["kind"] != "python" else "")


# The driver runs in a subprocess: blocks change the process (gymnasium's registry, threads, cwd, __main__).
DRIVER = r'''
import argparse, builtins, contextlib, io, json, os, runpy, signal, sys, time, traceback, types, warnings
from pathlib import Path

ROOT, jobs_file, results_file, work = Path(sys.argv[1]), sys.argv[2], sys.argv[3], Path(sys.argv[4])
sys.path.insert(0, str(ROOT))
jobs = json.loads(Path(jobs_file).read_text())
results = {}


class Parsed(Exception):
    pass


def on_alarm(signum, frame):
    raise TimeoutError(f"longer than {BLOCK_TIMEOUT_S} s")


signal.signal(signal.SIGALRM, on_alarm)
original_parse_args = argparse.ArgumentParser.parse_args


def parse_only(self, args=None, namespace=None):
    ns = original_parse_args(self, args, namespace)
    raise Parsed(ns)


def run_python(job):
    main = types.ModuleType("__main__")
    main.__dict__["__builtins__"] = builtins
    sys.modules["__main__"] = main
    with warnings.catch_warnings():
        warnings.filterwarnings("error", message=r".*is deprecated and will be removed", category=DeprecationWarning)
        exec(compile(job["code"], job["where"][0], "exec"), main.__dict__)


def run_rdino(job):
    from rewarding_dino_gym.cli.main import build_parser, main
    out = io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
        try:
            build_parser().parse_args(job["args"])
        except SystemExit as e:
            if e.code not in (0, None):
                raise RuntimeError(f"rdino's parser rejected it: {out.getvalue()[-1500:]}")
        if job["execute"]:
            rc = main(job["args"])
            if rc:
                raise RuntimeError(f"rdino exited {rc}: {out.getvalue()[-3000:]}")


def run_script(job):
    kind, target = job["target"].split(":", 1)
    if kind == "path" and not (ROOT / target).is_file():
        raise FileNotFoundError(f"no script {target}")
    out = io.StringIO()
    old_argv = sys.argv
    sys.argv = [target, *job["args"]]
    argparse.ArgumentParser.parse_args = parse_only
    try:
        with contextlib.redirect_stdout(out), contextlib.redirect_stderr(out):
            if kind == "module":
                runpy.run_module(target, run_name="__main__", alter_sys=True)
            else:
                runpy.run_path(str(ROOT / target), run_name="__main__")
    except Parsed:
        return
    except SystemExit as e:
        if e.code in (0, None) and "usage:" in out.getvalue():
            return  # --help
        raise RuntimeError(f"its parser rejected it (exit {e.code}): {out.getvalue()[-1500:]}")
    finally:
        argparse.ArgumentParser.parse_args = original_parse_args
        sys.argv = old_argv
    raise RuntimeError("the script ran without parsing its arguments with argparse: cannot check it, mark it")


for n, job in enumerate(jobs):
    cwd = work / f"job{n}"
    cwd.mkdir(parents=True)
    os.chdir(cwd)
    start = time.time()
    signal.alarm(BLOCK_TIMEOUT_S)
    try:
        {"python": run_python, "rdino": run_rdino, "script": run_script}[job["kind"]](job)
        results[job["id"]] = {"ok": True}
    except BaseException:
        results[job["id"]] = {"ok": False, "error": traceback.format_exc()[-6000:]}
    finally:
        signal.alarm(0)
    results[job["id"]]["seconds"] = round(time.time() - start, 1)
    Path(results_file).write_text(json.dumps(results, indent=1))
'''.replace("BLOCK_TIMEOUT_S", str(BLOCK_TIMEOUT_S))


@pytest.fixture(scope="module")
def driver_results(tmp_path_factory) -> dict:
    return run_driver(tmp_path_factory.mktemp("doc-blocks"))


@pytest.mark.parametrize("job", JOBS, ids=job_id)
def test_doc_block(job, driver_results):
    """A python block runs; a shell command parses (and runs, when cheap)."""
    result = driver_results.get(job["id"])
    what = job.get("text") or job["code"]
    assert result is not None, f"the driver died before {job['where']}:\n{driver_results['_driver']}"
    assert result["ok"], f"{job['where']}: {what}\n{result['error']}"


def test_every_block_runs_is_parsed_or_is_marked():
    assert PROBLEMS == []
    assert COUNTS["run"] >= 10 and COUNTS["parsed"] >= 10  # the docs hold real examples


def test_the_set_up_commands_are_what_ci_runs():
    """The README's two set-up commands (its first block) are lines of .ci/run, and getting-started repeats them."""
    first = parse_blocks(ROOT / "README.md")[0]
    assert first.lang == "bash" and first.reason is None
    ci_lines = {line.strip() for line in CI.read_text().splitlines()}
    parts = [p.strip() for line in first.code.splitlines() for p in line.split("#")[0].split("&&") if p.strip()]
    assert len(first.code.strip().splitlines()) == 2
    assert [p for p in parts if p in ci_lines] == ['pip install -e ".[dev]"', "MUJOCO_GL=egl python -m pytest -q"]
    assert [p for p in parts if p not in ci_lines] == ["rdino quickstart"]
    assert "mkdocs build --strict" in ci_lines
    assert first.code in [b.code for b in parse_blocks(DOCS / "getting-started.md")]


def test_readme_is_short_and_its_links_exist():
    text = (ROOT / "README.md").read_text()
    assert len(text.splitlines()) <= 200
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [t for t in targets if not re.match(r"^[a-z]+://", t)]
    assert local and [t for t in local if not (ROOT / t).exists()] == []


def test_the_docs_name_scripts_that_exist():
    """Every example, research script and benchmark the pages name is in the repository."""
    text = "\n".join(f.read_text() for f in doc_files())
    named = re.findall(r"(?<![\w/.])((?:examples|benchmarks|research)/[\w/.-]+\.(?:py|json))", text)
    missing = sorted({p for p in named
                      if "NAME" not in p and not (ROOT / p).is_file()}
                     | {m for m in re.findall(r"python -m (research\.\w+)", text)
                        if "NAME" not in m and not (ROOT / (m.replace(".", "/") + ".py")).is_file()})
    assert missing == []


def test_the_rl_grid_tables_in_the_docs_are_the_committed_csvs():
    from research import plot_rl as plot

    runs = plot.load_runs(ROOT / "research" / "results" / "rl-grid")
    page = (DOCS / "results" / "rl-grid.md").read_text()
    stale = [line for line in plot.summary(runs) + plot.per_task_table(runs) if line not in page]
    assert not stale, f"regenerate with python -m research.plot_rl research/results/rl-grid --per-task: {stale[:2]}"
    # the README shows every grid pooled (research.rl_table; tests/research/test_rl_table.py), never one grid alone
    readme = (ROOT / "README.md").read_text()
    assert [line for line in plot.summary(runs) if line.startswith("| ") and line in readme] == []


def load_hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    return hooks


MAX_CODE_LINE = 88
# Pages whose code blocks their owners have not wrapped to MAX_CODE_LINE yet; drop a page once it is wrapped.
UNWRAPPED_PAGES = {"docs/gallery.md", "docs/integrations/torchrl.md", "docs/integrations/sb3.md",
                   "docs/integrations/cleanrl.md", "docs/integrations/gymnasium-vector.md"}


def test_docs_code_lines_fit_the_page():
    """Every line of a code block under docs/ is at most MAX_CODE_LINE characters (a page's code column shows
    about that many without scrolling). The set-up block that getting-started repeats from README.md stays
    byte-equal to the README's (test_the_set_up_commands_are_what_ci_runs), so it is wrapped there."""
    setup = parse_blocks(ROOT / "README.md")[0].code
    long = [f"{b.file}:{b.line + 1 + i}: {len(line)} characters"
            for b in all_blocks() if b.file.startswith("docs/") and b.file not in UNWRAPPED_PAGES and b.code != setup
            for i, line in enumerate(b.code.splitlines()) if len(line) > MAX_CODE_LINE]
    assert long == [], f"re-wrap these code lines to <= {MAX_CODE_LINE} characters: {long}"


def test_test_markers_are_invisible_on_the_site():
    """``# tiny: VALUE`` is dropped inside code fences (the pages show the real value), and nowhere else."""
    hooks = load_hooks()
    page = ("Write `X = 5  # tiny: 1` to test with 1.\n\n```python\nTIMESTEPS = 1_000_000  # tiny: 32\n"
            "N = 2  # two envs\n```\n\n~~~~\n  STEPS = 150  # tiny: 12\n~~~~\nY = 3  # tiny: 1\n")
    shown = hooks.strip_test_markers(page)
    assert shown == ("Write `X = 5  # tiny: 1` to test with 1.\n\n```python\nTIMESTEPS = 1_000_000\n"
                     "N = 2  # two envs\n```\n\n~~~~\n  STEPS = 150\n~~~~\nY = 3  # tiny: 1\n")
    for f in doc_files():
        text = hooks.strip_test_markers(f.read_text())
        assert [b.where for b in parse_blocks(f, text) if "# tiny:" in b.code] == []


def test_the_shipped_head_reports_render_every_table():
    """The head report pages (docs/hooks.py head_report_page): every table row has its header's column count,
    and the model line names the head, though the shipped report.md files (checksummed) are not rewritten."""
    hooks = load_hooks()
    reports = sorted((ROOT / "weights").glob("*/report.md"))
    assert reports
    for report in reports:
        page = hooks.head_report_page(report)
        lines = page.splitlines()
        rows = [k for k, line in enumerate(lines) if line.lstrip().startswith("|")]
        for k in rows:
            header = next(j for j in range(k, -1, -1) if j - 1 not in rows)
            assert len(hooks.table_cells(lines[k])) == len(hooks.table_cells(lines[header])), (report, lines[k])
        assert f"- model: `{report.parent.name}`" in page and "- model: `.`" not in page


def test_every_figure_a_page_shows_is_served():
    """Pages link figures/<prefix>/...; the hook serves each prefix from a committed folder."""
    sources = load_hooks().figure_sources()
    missing = []
    for page in DOCS.rglob("*.md"):
        for link in re.findall(r"\]\(((?:\.\./)*figures/[^)\s]+)\)", page.read_text()):
            rel = link.lstrip("./").removeprefix("figures/")
            prefix, rest = rel.split("/", 1)
            if not (sources[f"figures/{prefix}"] / rest).is_file():
                missing.append(f"{page.relative_to(ROOT)}: {link}")
    assert missing == []


def test_the_generated_reference_covers_every_subcommand_and_subpackage():
    hooks = load_hooks()
    from rewarding_dino_gym.cli.main import SUBCOMMANDS

    cli = hooks.cli_reference()
    assert all(f"## `rdino {name}`" in cli for name in SUBCOMMANDS) and "usage: rdino train" in cli
    api = hooks.api_index()
    assert api.count(":::") == len(rewarding_dino_gym.__all__)
    subpackages = sorted(p.parent.name for p in (ROOT / "rewarding_dino_gym").glob("*/__init__.py"))
    pages = {p.stem for p in (DOCS / "reference" / "api").glob("*.md")}
    assert [s for s in subpackages if s not in pages and s != "weights"] == []


TINY_PACKAGE = {  # a package whose docstrings use every form of role the hook resolves
    "__init__.py": '''"""Root: :mod:`.sub`, :func:`~tinypkg.other.helper`, :class:`Thing` (lazy),
:class:`pathlib.Path`."""
_LAZY = {"Thing": ("tinypkg.sub", "Thing")}
''',
    "other.py": '''"""Other."""


def helper() -> None:
    """Help: :func:`.sub.Thing.go`, :mod:`..other`."""
''',
    "sub.py": '''"""Sub: :func:`~.other.helper`, :func:`helper`, :class:`the thing <.Thing>`, :meth:`Thing.go`.

Example:
    >>> 1
    1
"""

from tinypkg.other import helper


class Thing:
    """A thing: :meth:`go`, :meth:`~.sub.Thing.go`."""

    def go(self) -> None:
        """Go: :func:`.nowhere`, :mod:`.helper`."""


def _private() -> None:
    """Not on the site: :func:`.gone` is not reported."""
''',
}


def tiny_package(root: Path) -> Path:
    for name, text in TINY_PACKAGE.items():
        (root / "tinypkg").mkdir(parents=True, exist_ok=True)
        (root / "tinypkg" / name).write_text(text)
    return root


def test_cross_references_resolve_against_their_module(tmp_path, caplog):
    """docs/hooks.py RstDocstrings: a role's target is looked up from the module it appears in (``.x``: a name of
    the module, a sibling module, a name of one, up to the root; a bare name in the enclosing classes too; a full
    path as it is; an imported name or a lazy one at its definition), and becomes an autorefs link (``~``: the last
    part as the text); a target outside the package is code; one that names nothing is a warning."""
    import griffe

    hooks = load_hooks()
    with caplog.at_level("WARNING", logger="mkdocs.hooks.rdino"):
        pkg = griffe.load("tinypkg", search_paths=[str(tiny_package(tmp_path))],
                          extensions=griffe.load_extensions(hooks.RstDocstrings()))
    assert pkg.docstring.value.startswith("Root: [`sub`][tinypkg.sub], [`helper`][tinypkg.other.helper], "
                                          "[`Thing`][tinypkg.sub.Thing] (lazy),\n`pathlib.Path`.")
    assert pkg["sub"].docstring.value.startswith("Sub: [`helper`][tinypkg.other.helper], "
                                                 "[`helper`][tinypkg.other.helper], [`the thing`][tinypkg.sub.Thing], "
                                                 "[`Thing.go`][tinypkg.sub.Thing.go].\n\nExamples:\n")
    assert pkg["sub.Thing"].docstring.value == "A thing: [`go`][tinypkg.sub.Thing.go], [`go`][tinypkg.sub.Thing.go]."
    assert pkg["other.helper"].docstring.value == ("Help: [`sub.Thing.go`][tinypkg.sub.Thing.go], "
                                                   "[`other`][tinypkg.other].")
    assert pkg["sub.Thing.go"].docstring.value == "Go: `nowhere`, `helper`."
    dead = [r.getMessage() for r in caplog.records]
    assert len(dead) == 2 and all("tinypkg/sub.py:" in m and "tinypkg.sub.Thing.go" in m for m in dead), dead
    assert ":func:`.nowhere`" in dead[0] and ":mod:`.helper`" in dead[1]  # a function is not a module


def test_a_dead_cross_reference_fails_the_strict_build(tmp_path):
    """A role that names nothing fails ``mkdocs build --strict`` (the hook's warning); fixed, the page builds."""
    root = tiny_package(tmp_path / "src")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs" / "index.md").write_text("# Tiny\n\n::: tinypkg.sub\n\n::: tinypkg.other\n")
    (tmp_path / "mkdocs.yml").write_text(
        f"site_name: tiny\nstrict: true\nplugins:\n  - mkdocstrings:\n      handlers:\n        python:\n"
        f"          paths: [{root}]\n          options:\n            extensions: [{DOCS / 'hooks.py'}:RstDocstrings]\n"
        f"            show_root_heading: true\n            show_source: false\n")
    build = [sys.executable, "-m", "mkdocs", "build", "--strict", "-d", str(tmp_path / "site")]
    env = {**os.environ, "NO_MKDOCS_2_WARNING": "1"}
    failed = subprocess.run(build, cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert failed.returncode != 0 and "dead cross-reference :func:`.nowhere`" in failed.stderr, failed.stderr[-2000:]
    sub = root / "tinypkg" / "sub.py"
    sub.write_text(sub.read_text().replace(":func:`.nowhere`, :mod:`.helper`", ":func:`helper`"))
    built = subprocess.run(build, cwd=tmp_path, capture_output=True, text=True, timeout=300, env=env)
    assert built.returncode == 0, built.stderr[-2000:]
    page = (tmp_path / "site" / "index.html").read_text()
    assert 'href="#tinypkg.sub.Thing.go"' in page and ":func:" not in page


# Docstring examples: every module of the package (one without examples must still import).
def doctest_modules() -> list[str]:
    pkg = ROOT / "rewarding_dino_gym"
    names = []
    for path in sorted(pkg.rglob("*.py")):
        parts = path.relative_to(ROOT).with_suffix("").parts
        if parts[-1] != "__main__":  # importing one runs its command
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def module_path(name: str) -> Path:
    path = ROOT / Path(*name.split("."))
    return path / "__init__.py" if path.is_dir() else path.with_suffix(".py")


EXAMPLE_LINE = re.compile(r"^\s*>>> (?!#)")  # a comment-only >>> line is no example (doctest skips it)


@pytest.mark.parametrize("name", doctest_modules())
def test_doctests_run(name):
    """The module imports, doctest finds every example its source holds (none hides where the finder does not
    look), and they pass."""
    mod = importlib.import_module(name)
    found = sum(len(t.examples) for t in doctest.DocTestFinder().find(mod))
    written = sum(bool(EXAMPLE_LINE.match(line)) for line in module_path(name).read_text().splitlines())
    assert found == written, f"{name}: doctest finds {found} of its {written} examples"
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


# Examples the docs test does not run: each run of +SKIP lines has ``>>> # not run: REASON`` on the line before it.
SKIP_REASON = re.compile(r"^\s*>>> # not run: \S")
SKIPPED_EXAMPLES = {  # module -> its +SKIP lines, exactly: a new one needs a reason and an entry here
    "rewarding_dino_gym.tasks.robosuite_envs": 3,  # robosuite is an optional extra the docs test does not install
}
# Modules whose owners have not given their +SKIP lines a reason yet: at most this many; drop a module once done.
UNREASONED_SKIPS: dict[str, int] = {}


def skipped_examples(text: str) -> tuple[int, list[int]]:
    """``(+SKIP example lines, line numbers of those without a reason)`` of a module's source: a reason line
    covers the example lines after it up to the next blank line or example that runs."""
    count, unreasoned, reason = 0, [], False
    for no, line in enumerate(text.splitlines(), start=1):
        if not line.strip():
            reason = False
        elif SKIP_REASON.match(line):
            reason = True
        elif EXAMPLE_LINE.match(line):
            if "doctest: +SKIP" in line:
                count += 1
                unreasoned += [] if reason else [no]
            else:
                reason = False
    return count, unreasoned


def test_every_skipped_doctest_says_why():
    assert skipped_examples(">>> # not run: a GPU\n>>> a()  # doctest: +SKIP\n1\n>>> b()  # doctest: +SKIP\n\n"
                            ">>> c()  # doctest: +SKIP\n>>> d()\n>>> e()  # doctest: +SKIP\n") == (4, [6, 8])
    counts, unreasoned = {}, {}
    for name in doctest_modules():
        n, missing = skipped_examples(module_path(name).read_text())
        counts.update({name: n} if n else {})
        unreasoned.update({name: len(missing)} if missing else {})
    over = {m: n for m, n in unreasoned.items() if n > UNREASONED_SKIPS.get(m, 0)}
    assert over == {}, f"+SKIP examples without '>>> # not run: REASON' before them: {over}"
    reasoned = {m: n for m, n in counts.items() if m not in UNREASONED_SKIPS}
    assert reasoned == SKIPPED_EXAMPLES, "run the example, or give it a reason and update SKIPPED_EXAMPLES"


def test_public_classes_have_examples():
    missing = []
    for name in rewarding_dino_gym.__all__:
        obj = getattr(rewarding_dino_gym, name)
        if inspect.isclass(obj) and not issubclass(obj, Exception) and "Example" not in (obj.__doc__ or ""):
            missing.append(name)
    assert missing == []


def test_cli_imports_only_the_stage_it_runs():
    """``rdino --help`` imports no stage and no torch; ``rdino collect --help`` does not load the encoders."""
    code = ("import sys; from rewarding_dino_gym.cli.main import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print('MODULES', 'torch' in sys.modules, 'rewarding_dino_gym.training.loop' in sys.modules, "
            "'rewarding_dino_gym.collect.collector' in sys.modules)")
    cases = ((["--help"], "MODULES False False False"), (["collect", "--help"], "MODULES False False True"))
    for argv, expect in cases:
        out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120)
        assert expect in out.stdout, (argv, out.stdout[-500:], out.stderr[-1500:])


def run_driver(work: Path) -> dict:
    """Runs every job in one subprocess (see :data:`DRIVER`); the results by job id, plus ``_driver``."""
    jobs_file, results_file = work / "jobs.json", work / "results.json"
    jobs_file.write_text(json.dumps(JOBS))
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1", "PYTHONPATH": str(ROOT)}
    proc = subprocess.run([sys.executable, "-c", DRIVER, str(ROOT), str(jobs_file), str(results_file),
                           str(work / "cwd")], env=env, capture_output=True, text=True, timeout=DRIVER_TIMEOUT_S)
    results = json.loads(results_file.read_text()) if results_file.is_file() else {}
    results["_driver"] = {"rc": proc.returncode, "stderr": proc.stderr[-4000:]}
    return results


if __name__ == "__main__":  # the counts; with --run, every job's time and outcome too
    import tempfile

    print(COUNTS, f"{len(JOBS)} driver jobs,", f"{len(PROBLEMS)} problems")
    for p in PROBLEMS:
        print(" ", p)
    if "--run" in sys.argv:
        with tempfile.TemporaryDirectory() as tmp:
            res = run_driver(Path(tmp))
        for job in sorted(JOBS, key=lambda j: -res.get(j["id"], {}).get("seconds", 0)):
            r = res.get(job["id"], {})
            print(f"{r.get('seconds', '-'):>7} {'ok' if r.get('ok') else 'FAIL'} {job_id(job)}")
