"""Maintainability counts for the package (issue 21's before/after table): in-function imports, import loops,
functions over 60 lines, ``Any``-typed class fields, and modules over 500 lines.

  python tools/code_stats.py            # a markdown table
  python tools/code_stats.py --json     # the same numbers as JSON
"""

from __future__ import annotations

import argparse
import ast
import json
from pathlib import Path

PACKAGE = Path(__file__).resolve().parents[1] / "rewarding_dino_gym"


def module_name(path: Path) -> str:
    return path.relative_to(PACKAGE.parent).with_suffix("").as_posix().replace("/", ".").removesuffix(".__init__")


def imported_modules(node: ast.AST, here: str, is_package: bool = False) -> list[str]:
    """Package modules an import node names (relative imports resolved against ``here``; in a package's
    ``__init__`` one dot is the package itself)."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names if a.name.startswith(PACKAGE.name)]
    if isinstance(node, ast.ImportFrom):
        level = node.level - 1 if is_package else node.level
        base = (here.rsplit(".", level)[0] if level else here) if node.level else ""
        mod = ".".join(p for p in (base, node.module or "") if p)
        if not mod.startswith(PACKAGE.name):
            return []
        if node.module is None:  # from . import x
            return [f"{mod}.{a.name}" for a in node.names]
        return [mod]
    return []


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out, counter = {}, {}, [], set(), [], [0]

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in graph.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def resolve(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    """Edges to modules only (``from . import name`` of a non-module name points at the package)."""
    return {k: {d if d in graph else d.rsplit(".", 1)[0] for d in v} - {k} for k, v in graph.items()}


def stats() -> dict:
    in_function, long_functions, any_fields, big_modules = 0, [], [], []
    graph: dict[str, set[str]] = {}  # every import, module level or in a function
    top: dict[str, set[str]] = {}  # module-level imports only: the loops that bite at import time
    for path in sorted(PACKAGE.rglob("*.py")):
        here, pkg = module_name(path), path.name == "__init__.py"
        text = path.read_text()
        tree = ast.parse(text)
        if len(text.splitlines()) > 500:
            big_modules.append(f"{here} ({len(text.splitlines())})")
        deps = graph.setdefault(here, set())
        top_deps = top.setdefault(here, set())
        for node in ast.walk(tree):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > 60:
                    long_functions.append(f"{here}.{node.name} ({n})")
                for sub in ast.walk(node):
                    if isinstance(sub, (ast.Import, ast.ImportFrom)):
                        in_function += 1
                        deps.update(m for m in imported_modules(sub, here, pkg) if m != here)
            elif isinstance(node, ast.ClassDef):
                for item in node.body:
                    if isinstance(item, ast.AnnAssign) and "Any" in ast.unparse(item.annotation):
                        any_fields.append(f"{here}.{node.name}.{ast.unparse(item.target)}")
        for node in tree.body:
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                mods = [m for m in imported_modules(node, here, pkg) if m != here]
                deps.update(mods)
                top_deps.update(mods)
    graph, top = resolve(graph), resolve(top)
    return {"in_function_imports": in_function, "import_loops_module_level": cycles(top),
            "import_loops_any_level": cycles(graph),
            "functions_over_60_lines": long_functions, "any_typed_fields": any_fields,
            "modules_over_500_lines": big_modules}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--json", action="store_true")
    s = stats()
    if p.parse_args().json:
        print(json.dumps(s, indent=1))
        return
    print("| count | value |\n|---|---|")
    for k, v in s.items():
        print(f"| {k.replace('_', ' ')} | {v if isinstance(v, int) else len(v)} |")
    for k in ("import_loops_module_level", "import_loops_any_level", "functions_over_60_lines", "any_typed_fields",
              "modules_over_500_lines"):
        print(f"\n{k}: {s[k]}")


if __name__ == "__main__":
    main()
