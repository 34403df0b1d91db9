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
CHEAP = {("weights", "list"), ("weights", "verify"), ("weights", "card"), ("weights", "path"), ("smoke", None)}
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


def parse_blocks(path: Path) -> list[Block]:
    """The fenced blocks of a Markdown file (fences may be indented, as in lists and admonitions)."""
    lines = path.read_text().splitlines()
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
    readme = (ROOT / "README.md").read_text()
    assert [line for line in plot.summary(runs) if line not in readme] == []


def load_hooks():
    spec = importlib.util.spec_from_file_location("docs_hooks", DOCS / "hooks.py")
    hooks = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(hooks)
    return hooks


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
    assert hooks.rst_to_markdown(":class:`~.renderer.RenderSpec` and :func:`foo`\n    Example:\n") == \
        "`renderer.RenderSpec` and `foo`\n    Examples:\n"


# Docstring examples: every module of the package with a `>>>` line.
def doctest_modules() -> list[str]:
    pkg = ROOT / "rewarding_dino_gym"
    names = []
    for path in sorted(pkg.rglob("*.py")):
        if ">>> " in path.read_text():
            parts = path.relative_to(ROOT).with_suffix("").parts
            names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


@pytest.mark.parametrize("name", doctest_modules())
def test_docstring_examples_run(name):
    mod = importlib.import_module(name)
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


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
