"""The 0.1 layout's import paths and names, kept working for one release (0.2) with a ``DeprecationWarning``.

0.2 moved the flat package into one subpackage per pipeline stage (``CHANGELOG.md`` lists every move). An old
module path (``rewarding_dino_gym.vec_shaping``) imports as an alias of its new home: the import warns, naming the
new path, and every attribute is the new module's. Where an old module's name is now a subpackage's
(``collect``, ``tasks``, ``model``, ``shaping``, ``cli``, ``hub``), the subpackage forwards the old module's
names the same way
(:func:`forward_names`). Renamed functions warn when called (:func:`renamed`).
"""

from __future__ import annotations

import functools
import importlib
import importlib.abc
import importlib.machinery
import sys
import warnings
from collections.abc import Callable
from types import ModuleType
from typing import Any

PKG = "rewarding_dino_gym"
REMOVED_IN = "0.3"

# old module (relative to the package) -> its new home. Those whose name is now a subpackage's are forwarded
# by that subpackage (NAME_HOMES) rather than aliased here.
MOVED_MODULES: dict[str, str] = {
    "defaults": "common.defaults", "checksums": "common.checksums", "trust": "common.trust",
    "plotting": "common.plotting", "ray_jobs": "common.ray_jobs",
    "_compat": "rendering.headless_gl", "render": "rendering.renderer", "meshes": "rendering.meshes",
    "task_spec": "tasks.spec", "envs": "tasks.factory", "robosuite_tasks": "tasks.robosuite_envs",
    "pick_cube": "tasks.pick_cube", "pick_cube.env": "tasks.pick_cube.env",
    "pick_cube.expert": "tasks.pick_cube.expert", "pick_cube.scene": "tasks.pick_cube.scene",
    "dataset": "collect.dataset", "policies": "collect.policies",
    "registry": "hub.registry",
    "encoders": "model.encoders", "dinov3_weights": "model.dinov3_formats", "head": "model.head",
    "surrogate": "model.surrogate", "precision": "model.precision", "provenance": "model.provenance",
    "vector": "shaping.gym_vector", "vec_shaping": "shaping.sb3", "sb3": "shaping.sb3",
    "torchrl_shaping": "shaping.torchrl_transform", "diagnostics": "shaping.diagnostics",
    "embed": "features.embed", "compress": "features.compress",
    "train": "training.loop", "train_state": "training.checkpoint", "pairs": "training.pairs",
    "losses": "training.losses", "batches": "training.batches", "ddp": "training.ddp", "presets": "training.presets",
    "evaluate": "evaluation.evaluate", "metrics": "evaluation.metrics", "report": "evaluation.report",
    "score": "evaluation.score",
    "weights": "publish", "config_cli": "cli.config", "smoke": "cli.smoke",
}
# old module whose name is now a subpackage -> the module its names live in now
NAME_HOMES: dict[str, str] = {"collect": "collect.collector", "tasks": "tasks.catalogue",
                              "model": "model.reward_model", "shaping": "shaping.pbrs",
                              "cli": "cli.main", "hub": "hub.resolve"}


def _warn(old: str, new: str, stacklevel: int = 3) -> None:
    warnings.warn(f"{old} is deprecated and will be removed in {REMOVED_IN}: use {new}", DeprecationWarning,
                  stacklevel=stacklevel)


class _AliasLoader(importlib.abc.Loader):
    """Executes an old path as a module whose attributes are the new module's (read through on every access)."""

    def __init__(self, new: str) -> None:
        self.new = new

    def exec_module(self, module: ModuleType) -> None:
        _warn(f"module {module.__name__}", f"module {self.new}", stacklevel=7)
        target = importlib.import_module(self.new)
        module.__getattr__ = lambda name: getattr(target, name)  # type: ignore[method-assign]
        module.__dir__ = lambda: dir(target)  # type: ignore[method-assign]
        module.__doc__ = f"Deprecated alias of :mod:`{self.new}`."
        if hasattr(target, "__path__"):
            module.__path__ = []  # a package: its submodules resolve through the finder, not the file system


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Finds only the old module paths of :data:`MOVED_MODULES`; every other import passes it by."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        old = fullname.removeprefix(PKG + ".")
        if old == fullname or old not in MOVED_MODULES:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(f"{PKG}.{MOVED_MODULES[old]}"))


def install() -> None:
    """Put the finder in front of the path finders, once (the old ``weights`` path is also a folder's name)."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())


def forward_names(package: str) -> Callable[[str], Any]:
    """A subpackage's module ``__getattr__`` that serves the old same-named module's names, with a warning."""
    home = f"{PKG}.{NAME_HOMES[package.removeprefix(PKG + '.')]}"

    def __getattr__(name: str) -> Any:
        if name.startswith("__"):
            raise AttributeError(name)
        value = getattr(importlib.import_module(home), name, _MISSING)
        if value is _MISSING:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        _warn(f"{package}.{name}", f"{home}.{name}")
        return value

    return __getattr__


_MISSING = object()


def renamed(old: str, new: Callable[..., Any], new_path: str) -> Callable[..., Any]:
    """``new`` under its old name ``old``: calling it warns, naming ``new_path``."""

    @functools.wraps(new)
    def call(*args: Any, **kwargs: Any) -> Any:
        _warn(old, new_path)
        return new(*args, **kwargs)

    call.__name__ = call.__qualname__ = old.rpartition(".")[2]
    call.__doc__ = f"Deprecated (removed in {REMOVED_IN}): use :func:`{new_path}`."
    return call
