"""The shipped heads' registry (``registry.json``): where it lives in the package, and its one reader."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from rewarding_dino_gym.common.trust import contained

# The shipped heads travel inside the package: in a checkout ``rewarding_dino_gym/weights`` is a link to the
# repository's ``weights/`` (the source of truth), which setuptools copies into the wheel as package data.
PACKAGE_WEIGHTS = Path(__file__).parents[1] / "weights"
REGISTRY_NAME = "registry.json"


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
