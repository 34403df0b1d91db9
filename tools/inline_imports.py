"""List the imports made inside functions (``python tools/inline_imports.py``): each must say why on its line.

The house rule (DEVELOPERS.md): imports at the top unless there is a reason, an optional extra or a heavy
dependency off the import path; the reason is the import line's trailing comment. Exits 1 when one has none.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path


def inline_imports(root: Path) -> list[tuple[str, int, str]]:
    """``(file, line, source line)`` of every import statement inside a function under ``root``."""
    found = []
    for f in sorted(root.rglob("*.py")):
        text = f.read_text()
        lines = text.split("\n")
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                for sub in ast.walk(node):
                    if isinstance(sub, (ast.Import, ast.ImportFrom)):
                        found.append((f.as_posix(), sub.lineno, lines[sub.end_lineno - 1].strip()))
    return sorted(set(found))


def main() -> int:
    found = inline_imports(Path(__file__).resolve().parents[1] / "rewarding_dino_gym")
    missing = [x for x in found if "#" not in x[2]]
    for f, n, line in found:
        print(f"{f.split('rewarding_dino_gym/', 1)[-1]}:{n}: {line}")
    print(f"{len(found)} in-function imports, {len(missing)} without a reason")
    return 1 if missing else 0


if __name__ == "__main__":
    sys.exit(main())
