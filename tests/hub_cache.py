"""A Hugging Face hub cache laid out on disk as huggingface_hub leaves it after a download (for offline tests)."""

from __future__ import annotations

from pathlib import Path


def lay_out_hub_cache(cache: Path, repo: str, files: dict[str, bytes], commit: str = "a" * 40) -> Path:
    """``cache/models--owner--name/{refs/main, snapshots/<commit>/<files>}``; returns the snapshot folder."""
    root = cache / f"models--{repo.replace('/', '--')}"
    (root / "refs").mkdir(parents=True, exist_ok=True)
    (root / "refs" / "main").write_text(commit)
    snap = root / "snapshots" / commit
    snap.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (snap / name).write_bytes(data)
    return snap
