"""The 0.2 import paths and names that 0.3 renamed or moved, kept working for one release with a
``DeprecationWarning`` (removed in 0.4; ``CHANGELOG.md`` lists every one).

An old module path (``rewarding_dino_gym.publish``) imports as an alias of its new home: the import warns, naming
the new path, and every attribute is the new module's. Renamed functions warn when called (:func:`renamed`), a
module's moved names warn when read (:func:`moved_names`), and renamed keyword arguments warn when passed
(:func:`renamed_kwarg`). A stdlib-only leaf: any module may import it.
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
REMOVED_IN = "0.4"

# old module (relative to the package) -> its new home
MOVED_MODULES: dict[str, str] = {
    "publish": "hub.publish",
    "quickstart": "cli.quickstart",
    "model.dinov3_formats": "model.families.dinov3",  # 0.3: one module per encoder family
}


# Frames of these packages are skipped when a warning names the line that caused it: a user's gym.make call
# passes through gymnasium before it reaches this package, and Python shows a DeprecationWarning only when it is
# attributed to the user's own module (__main__).
_LIBRARY_FRAMES = (PKG, "gymnasium", "importlib")


def user_stacklevel() -> int:
    """The ``stacklevel`` that attributes a warning raised by the caller of this function to the first frame
    outside this package and gymnasium (the user's line), as Python 3.12's ``skip_file_prefixes`` does.

    Returns:
        The ``stacklevel`` to pass to ``warnings.warn`` in the calling function.
    """
    frame, level = sys._getframe(1), 1
    while frame is not None and (frame.f_globals.get("__name__") or "").split(".")[0] in _LIBRARY_FRAMES:
        frame, level = frame.f_back, level + 1
    return level


def warn_deprecated(old: str, new: str, stacklevel: int | None = None) -> None:
    """Warn that a 0.2 name is deprecated, naming its replacement.

    Args:
        old: what was used (``"module rewarding_dino_gym.publish"``, ``"f(weights=...)"``).
        new: what to use instead.
        stacklevel: ``warnings.warn``'s; None: the user's line (:func:`user_stacklevel`).

    Warns:
        DeprecationWarning: always: ``"<old> is deprecated and will be removed in 0.4: use <new>"``.

    Example:
        >>> import warnings
        >>> with warnings.catch_warnings(record=True) as caught:
        ...     warnings.simplefilter("always")
        ...     warn_deprecated("old_name", "new_name")
        >>> str(caught[0].message)
        'old_name is deprecated and will be removed in 0.4: use new_name'
    """
    warnings.warn(f"{old} is deprecated and will be removed in {REMOVED_IN}: use {new}", DeprecationWarning,
                  stacklevel=stacklevel or user_stacklevel())


class _AliasLoader(importlib.abc.Loader):
    """Executes an old path as a module whose attributes are the new module's (read through on every access)."""

    def __init__(self, new: str) -> None:
        self.new = new

    def exec_module(self, module: ModuleType) -> None:
        warn_deprecated(f"module {module.__name__}", f"module {self.new}")
        target = importlib.import_module(self.new)
        module.__getattr__ = lambda name: getattr(target, name)  # type: ignore[method-assign]
        module.__dir__ = lambda: dir(target)  # type: ignore[method-assign]
        module.__doc__ = f"Deprecated alias of :mod:`{self.new}`."
        if hasattr(target, "__path__"):
            module.__path__ = []  # a package: its submodules resolve through the finder, not the file system


class MovedModuleFinder(importlib.abc.MetaPathFinder):
    """Finds only the old module paths of :data:`MOVED_MODULES`; every other import passes it by."""

    def find_spec(self, fullname: str, path: Any = None, target: Any = None) -> importlib.machinery.ModuleSpec | None:
        """The import system's hook: a spec for an old module path, None for anything else.

        Args:
            fullname: the module being imported.
            path: the parent package's ``__path__`` (unused).
            target: the module being reloaded (unused).

        Returns:
            A spec whose loader makes the module an alias of its new home (and warns); None: not an old path.
        """
        old = fullname.removeprefix(PKG + ".")
        if old == fullname or old not in MOVED_MODULES:
            return None
        return importlib.machinery.ModuleSpec(fullname, _AliasLoader(f"{PKG}.{MOVED_MODULES[old]}"))


def install() -> None:
    """Put the finder in front of the path finders, once."""
    if not any(isinstance(f, MovedModuleFinder) for f in sys.meta_path):
        sys.meta_path.insert(0, MovedModuleFinder())


def renamed(old: str, new: Callable[..., Any], new_path: str) -> Callable[..., Any]:
    """A function under its old name: calling it warns, naming the new one.

    Args:
        old: the old dotted name (its last part becomes the function's ``__name__``).
        new: the function it now is.
        new_path: the new dotted name, for the warning.

    Returns:
        A wrapper that warns (``DeprecationWarning``) and calls ``new``.
    """

    @functools.wraps(new)
    def call(*args: Any, **kwargs: Any) -> Any:
        warn_deprecated(old, new_path)
        return new(*args, **kwargs)

    call.__name__ = call.__qualname__ = old.rpartition(".")[2]
    call.__doc__ = f"Deprecated (removed in {REMOVED_IN}): use :func:`{new_path}`."
    return call


def moved_names(module: str, moved: dict[str, str]) -> Callable[[str], Any]:
    """A module ``__getattr__`` serving the names that moved out of a module, with a warning naming the new home.

    Args:
        module: the module's name (for the messages).
        moved: old name -> ``"new.module:attr"`` (``"new.module"`` alone: the same name there).

    Returns:
        The ``__getattr__``: a moved name warns (``DeprecationWarning``) and is imported from its new home; any other
        missing name raises ``AttributeError`` as usual.
    """

    def __getattr__(name: str) -> Any:
        if name not in moved:
            raise AttributeError(f"module {module!r} has no attribute {name!r}")
        home, _, attr = moved[name].partition(":")
        warn_deprecated(f"{module}.{name}", f"{home}.{attr or name}")
        return getattr(importlib.import_module(home), attr or name)

    return __getattr__


def renamed_kwarg(where: str, kwargs: dict[str, Any], old: str, new: str) -> dict[str, Any]:
    """Keyword arguments with a deprecated keyword renamed.

    Args:
        where: the function's public name (for the messages).
        kwargs: the keyword arguments as passed (not modified).
        old: the deprecated keyword.
        new: its new name.

    Returns:
        ``kwargs`` itself when ``old`` is not in it, else a copy with ``old`` renamed to ``new``.

    Raises:
        TypeError: both ``old`` and ``new`` (not None) were passed.

    Warns:
        DeprecationWarning: ``old`` was passed.
    """
    if old not in kwargs:
        return kwargs
    if kwargs.get(new) is not None:
        raise TypeError(f"{where}: pass {new}= only ({old}= is its deprecated name), not both")
    warn_deprecated(f"{where}({old}=...)", f"{where}({new}=...)")
    out = dict(kwargs)
    out[new] = out.pop(old)
    return out
