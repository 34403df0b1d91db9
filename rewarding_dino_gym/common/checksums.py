"""File checksums, shared by the shipped heads' registry (:mod:`.weights`) and hub downloads (:mod:`.hub`)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from rewarding_dino_gym.common.trust import contained


def sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def mismatched(directory: Path, digests: dict[str, str]) -> list[str]:
    """Names in ``digests`` (file name -> sha256) whose file in ``directory`` is missing or differs."""
    paths = {f: contained(directory, f, "checksummed file") for f in digests}  # a listed name may not leave it
    return [f for f, d in digests.items() if not paths[f].is_file() or sha256(paths[f]) != d]
