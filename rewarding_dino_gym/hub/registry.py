"""The shipped heads' registry (``registry.json``): where it lives in the package, and its one reader."""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from rewarding_dino_gym.common.trust import contained

# The shipped heads travel inside the package: in a checkout ``rewarding_dino_gym/weights`` is a link to the
# repository's ``weights/`` (the source of truth), which setuptools copies into the wheel as package data.
PACKAGE_WEIGHTS = Path(__file__).parents[1] / "weights"
REGISTRY_NAME = "registry.json"
HEAD_WEIGHTS_ENV_VAR = "RDINO_WEIGHTS"
REPO_WEIGHTS = PACKAGE_WEIGHTS  # the same folder seen from a checkout


def default_weights() -> Path:
    """``$RDINO_WEIGHTS``, else the registry's default checkpoint shipped in the package (``rdino weights list``)."""
    if os.environ.get(HEAD_WEIGHTS_ENV_VAR):
        return Path(os.environ[HEAD_WEIGHTS_ENV_VAR])
    return shipped_weights()


def shipped_or_path(weights: str | None) -> str | None:
    """A shipped head's registry name (``rdino weights list``) as its folder here; anything else as given."""
    if weights is None:
        return None
    return str(shipped_weights(weights)) if weights in read_registry(PACKAGE_WEIGHTS)["models"] else weights


def shipped_weights(name: str | None = None) -> Path:
    """The folder of a shipped checkpoint (default: the registry's default), from the package data."""
    try:
        reg = read_registry(PACKAGE_WEIGHTS)
    except FileNotFoundError as e:
        raise FileNotFoundError(f"no reward model given and none shipped ({e}): pass weights=DIR (a directory from "
                                f"rdino train) or a hub repo, set ${HEAD_WEIGHTS_ENV_VAR}, or reinstall the package "
                                "from its wheel") from e
    name = name or reg["default"]
    if name not in reg["models"]:
        raise ValueError(f"no shipped checkpoint {name!r}; shipped: {sorted(reg['models'])}")
    return entry_dir(PACKAGE_WEIGHTS, reg["models"][name])


def read_registry(root: Path = PACKAGE_WEIGHTS) -> dict[str, Any]:
    """``root/registry.json``: the default head's name and each registered head's entry (path, tasks, sha256)."""
    path = Path(root) / REGISTRY_NAME
    if not path.is_file():
        raise FileNotFoundError(f"no head registry at {path} (an install without package data, or a new heads "
                                "folder: `rdino weights publish NAME --model DIR --root DIR` makes one)")
    return json.loads(path.read_text())


def entry_dir(root: Path, entry: dict[str, Any]) -> Path:
    """A registry entry's model directory, which must lie inside the registry's folder (trust.contained)."""
    return contained(root, entry["path"], f"{REGISTRY_NAME} model path")


def shipped_head_dir(name: str, root: Path = PACKAGE_WEIGHTS) -> Path | None:
    """The folder of the shipped head registered as ``name`` (``rdino weights list``), or None if none is."""
    try:
        models = read_registry(root)["models"]
    except FileNotFoundError:
        return None
    return entry_dir(root, models[name]) if name in models else None
