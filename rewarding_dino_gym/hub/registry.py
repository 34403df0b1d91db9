"""The shipped heads' registry (``registry.json``): where it lives in the package, and its one reader."""

from __future__ import annotations

import json
import os
import warnings
from pathlib import Path
from typing import Any

from rewarding_dino_gym._deprecated import REMOVED_IN, renamed
from rewarding_dino_gym.common.trust import contained

# The shipped heads travel inside the package: in a checkout ``rewarding_dino_gym/weights`` is a link to the
# repository's ``weights/`` (the source of truth), which setuptools copies into the wheel as package data.
PACKAGE_WEIGHTS = Path(__file__).parents[1] / "weights"
REGISTRY_NAME = "registry.json"
#: The reward head the registered ids use when none is passed (a model directory, shipped name or hub repo).
HEAD_ENV_VAR = "RDINO_HEAD"
#: 0.2's name of :data:`HEAD_ENV_VAR`, still read (with a ``DeprecationWarning``) until it is removed.
OLD_HEAD_ENV_VAR = "RDINO_WEIGHTS"


def head_from_env() -> str | None:
    """The head the environment names.

    Returns:
        ``$RDINO_HEAD``, else the deprecated ``$RDINO_WEIGHTS``, else None (unset or empty).

    Warns:
        DeprecationWarning: the head came from ``$RDINO_WEIGHTS``.
    """
    if os.environ.get(HEAD_ENV_VAR):
        return os.environ[HEAD_ENV_VAR]
    if os.environ.get(OLD_HEAD_ENV_VAR):
        warnings.warn(f"${OLD_HEAD_ENV_VAR} is deprecated and will be removed in {REMOVED_IN}: set ${HEAD_ENV_VAR}",
                      DeprecationWarning, stacklevel=3)
        return os.environ[OLD_HEAD_ENV_VAR]
    return None


def default_head() -> Path:
    """The head to use when none is passed.

    Returns:
        ``$RDINO_HEAD`` (as a path, whatever it names), else the folder of the registry's default head shipped
        in the package (``rdino heads list``).

    Raises:
        FileNotFoundError: no variable is set and the package ships no registry.

    Warns:
        DeprecationWarning: the head came from ``$RDINO_WEIGHTS``.
    """
    from_env = head_from_env()
    return Path(from_env) if from_env else shipped_head()


def shipped_or_path(head: str | None) -> str | None:
    """A shipped head's registry name as its folder here; anything else as given.

    Args:
        head: a shipped head's name (``rdino heads list``), a path, a hub repo, or None.

    Returns:
        The shipped head's folder as a string, ``head`` itself when it is no shipped name, None for None.

    Raises:
        FileNotFoundError: the package ships no registry.
    """
    if head is None:
        return None
    return str(shipped_head(head)) if head in read_registry(PACKAGE_WEIGHTS)["models"] else head


def shipped_head(name: str | None = None) -> Path:
    """The folder of a shipped head, from the package data.

    Args:
        name: its registry name; None: the registry's default head.

    Returns:
        The head's folder (inside the package's weights folder).

    Raises:
        FileNotFoundError: the package ships no registry.
        ValueError: no shipped head has that name.

    Example:
        >>> shipped_head("rdino-surrogate-v2-s16d4-64m02-24task").name
        'rdino-surrogate-v2-s16d4-64m02-24task'
    """
    try:
        reg = read_registry(PACKAGE_WEIGHTS)
    except FileNotFoundError as e:
        raise FileNotFoundError(f"no reward head given and none shipped ({e}): pass head=DIR (a directory from "
                                f"rdino train) or a hub repo, set ${HEAD_ENV_VAR}, or reinstall the package "
                                "from its wheel") from e
    name = name or reg["default"]
    if name not in reg["models"]:
        raise ValueError(f"no shipped checkpoint {name!r}; shipped: {sorted(reg['models'])}")
    return entry_dir(PACKAGE_WEIGHTS, reg["models"][name])


def read_registry(root: Path = PACKAGE_WEIGHTS) -> dict[str, Any]:
    """A heads folder's registry.

    Args:
        root: the folder holding ``registry.json`` (default: the package's shipped heads).

    Returns:
        ``registry.json``: ``default`` (the default head's name) and ``models`` (name -> entry: path, tasks,
        sha256, ...).

    Raises:
        FileNotFoundError: ``root`` has no ``registry.json``.

    Example:
        >>> reg = read_registry()
        >>> reg["default"] in reg["models"]
        True
    """
    path = Path(root) / REGISTRY_NAME
    if not path.is_file():
        raise FileNotFoundError(f"no head registry at {path} (an install without package data, or a new heads "
                                "folder: `rdino heads publish NAME --model DIR --root DIR` makes one)")
    return json.loads(path.read_text())


def entry_dir(root: Path, entry: dict[str, Any]) -> Path:
    """A registry entry's model directory, which must lie inside the registry's folder.

    Args:
        root: the registry's folder.
        entry: the entry (its ``path``, relative to ``root``).

    Returns:
        The model directory.

    Raises:
        ValueError: the path leaves ``root`` (:func:`~rewarding_dino_gym.common.trust.contained`).
    """
    return contained(root, entry["path"], f"{REGISTRY_NAME} model path")


def shipped_head_dir(name: str, root: Path = PACKAGE_WEIGHTS) -> Path | None:
    """The folder of the head registered under a name, if one is.

    Args:
        name: a registry name (``rdino heads list``).
        root: the registry's folder (default: the package's shipped heads).

    Returns:
        The head's folder; None when no head has that name or ``root`` has no registry.
    """
    try:
        models = read_registry(root)["models"]
    except FileNotFoundError:
        return None
    return entry_dir(root, models[name]) if name in models else None


# 0.2 names, kept for one release: each warns on use, naming its replacement
default_weights = renamed("rewarding_dino_gym.hub.registry.default_weights", default_head,
                          "rewarding_dino_gym.hub.registry.default_head")
shipped_weights = renamed("rewarding_dino_gym.hub.registry.shipped_weights", shipped_head,
                          "rewarding_dino_gym.hub.registry.shipped_head")
