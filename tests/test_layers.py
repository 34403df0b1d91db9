"""The package's architecture holds: layers import only downwards, no import circle, no oversized module.

Each subpackage is one stage or support layer; a module may import its own subpackage and lower layers only (also
inside functions, where a lazy import would otherwise hide an upward dependency). A module may take a layer of its
own (``hub.load``, ``hub.publish``: the hub's high side, which builds and writes models, above the low side the
model code uses). The model and hub code import nothing from the gymnasium registration; the stages import nothing
from the CLI.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "rewarding_dino_gym"
# low -> high; one rank may hold several subpackages that must not import each other
RANKS: dict[str, int] = {
    "_deprecated": 0, "common": 0, "rendering": 1, "tasks": 2, "hub": 3, "model": 4, "collect": 4,
    "features": 5, "shaping": 5, "training": 6, "evaluation": 6, "hub.load": 7, "hub.publish": 7, "make": 8,
    "registration": 9, "cli": 10, "__init__": 11,
}


def layer(module: str) -> str:
    """``rewarding_dino_gym.model.head`` -> ``model``; a module with a layer of its own (``hub.load``) -> itself;
    the package itself -> ``__init__``."""
    parts = module.split(".")
    if ".".join(parts[1:3]) in RANKS:
        return ".".join(parts[1:3])
    return parts[1] if len(parts) > 1 else "__init__"


def module_name(path: Path) -> str:
    rel = path.relative_to(PKG.parent).with_suffix("")
    parts = list(rel.parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(path: Path, top_level_only: bool = False) -> set[str]:
    """The package modules ``path`` imports (absolute imports; the package uses no relative ones)."""
    tree = ast.parse(path.read_text())
    nodes = tree.body if top_level_only else list(ast.walk(tree))
    found = set()
    for node in nodes:
        if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("rewarding_dino_gym"):
            assert node.level == 0, f"{path}: relative import"
            found.add(node.module)
            found.update(f"{node.module}.{a.name}" for a in node.names if (PKG.parent / node.module.replace(
                ".", "/") / a.name).is_dir() or (PKG.parent / f"{node.module.replace('.', '/')}/{a.name}.py").exists())
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names if a.name.startswith("rewarding_dino_gym"))
    return found


MODULES = {module_name(p): p for p in sorted(PKG.rglob("*.py"))}


def test_every_module_has_a_layer():
    assert {layer(m) for m in MODULES} <= set(RANKS), {layer(m) for m in MODULES} - set(RANKS)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_run_downwards_only(module):
    own = layer(module)
    upward = [m for m in imports(MODULES[module]) if layer(m) != own and not (
        RANKS[layer(m)] < RANKS[own] or (layer(m) == "_deprecated"))]
    assert upward == [], f"{module} imports {upward} (layer {own!r} may import only lower layers: {RANKS})"


def test_model_weights_and_stages_import_neither_registration_nor_cli():
    for module, path in MODULES.items():
        deps = {layer(m) for m in imports(path)}
        if layer(module) in ("model", "hub", "hub.load", "hub.publish"):
            assert "registration" not in deps, module
        if layer(module) not in ("cli", "__init__"):
            assert "cli" not in deps, module


def test_no_import_circle():
    graph = {m: {d for d in imports(p, top_level_only=True) if d in MODULES and d != m} for m, p in MODULES.items()}
    state: dict[str, int] = {}
    circles: list[str] = []

    def visit(m: str, stack: list[str]) -> None:
        state[m] = 1
        for d in graph[m]:
            if state.get(d) == 1:
                circles.append(" -> ".join([*stack[stack.index(d):], d]))
            elif d not in state:
                visit(d, [*stack, d])
        state[m] = 2

    for m in graph:
        if m not in state:
            visit(m, [m])
    assert circles == [], circles


@pytest.mark.parametrize("module", sorted(MODULES))
def test_modules_stay_small(module):
    assert len(MODULES[module].read_text().splitlines()) <= 500, module
