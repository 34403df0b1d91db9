"""Hub caches laid out on disk as huggingface_hub and torch.hub leave them after a download (for offline tests)."""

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


def lay_out_torch_hub_cache(torch_home: Path, files: dict[str, bytes]) -> Path:
    """``torch_home/hub/checkpoints/<files>``, where ``torch.hub.load_state_dict_from_url`` keeps its downloads;
    returns ``torch_home`` (the ``$TORCH_HOME`` to set)."""
    checkpoints = torch_home / "hub" / "checkpoints"
    checkpoints.mkdir(parents=True, exist_ok=True)
    for name, data in files.items():
        (checkpoints / name).write_bytes(data)
    return torch_home
