"""File checksums, shared by the shipped heads' registry (:mod:`rewarding_dino_gym.hub.registry`) and hub downloads
(:mod:`rewarding_dino_gym.hub.resolve`)."""

from __future__ import annotations

import hashlib
from pathlib import Path

from rewarding_dino_gym.common.trust import contained


def sha256(path: Path) -> str:
    """The SHA-256 of a file's bytes, read in 1 MiB blocks.

    Args:
        path: the file.

    Returns:
        The hex digest.
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def mismatched(directory: Path, digests: dict[str, str]) -> list[str]:
    """The files of ``digests`` that are missing from ``directory`` or differ.

    Args:
        directory: the folder the names are relative to.
        digests: file name -> expected sha256.

    Returns:
        The names whose file is missing or has another digest ([]: all match).

    Raises:
        ValueError: a name leaves ``directory`` (:func:`~.trust.contained`).
    """
    paths = {f: contained(directory, f, "checksummed file") for f in digests}  # a listed name may not leave it
    return [f for f, d in digests.items() if not paths[f].is_file() or sha256(paths[f]) != d]
