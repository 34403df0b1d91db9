"""Heads from the Hugging Face hub, as timm and transformers users expect: a repo id where a directory goes.

``RewardModel.from_pretrained("user/repo")``, ``gym.make(id, head="user/repo")``, the vector helpers and
``rdino evaluate/score`` accept, besides a local directory or a shipped head's registry name
(``rdino-surrogate-v2-s16d4-64m02-24task``), a hub repo written by ``rdino heads push``:
``user/repo`` (when no such local path exists) or ``hf-hub:user/repo[@revision]``. It is downloaded through
``huggingface_hub`` into its cache (so ``revision`` pins a commit or tag, ``$HF_TOKEN`` / ``hf auth login`` or
``token=`` reach private repos, and ``HF_HUB_OFFLINE=1`` uses the cached copy without the network), then every
file's sha256 is checked against the ``registry_entry.json`` the push uploaded beside it. The encoder binding is
checked as for any head (:class:`~rewarding_dino_gym.model.reward_model.EncoderMismatchError` before anything is
scored).
"""

from __future__ import annotations

import json
import os
import re
from pathlib import Path

from huggingface_hub import snapshot_download

from rewarding_dino_gym.common.checksums import mismatched
from rewarding_dino_gym.hub.registry import shipped_head_dir
from rewarding_dino_gym.hub.repo_ids import HUB_PREFIX, hub_repo

REGISTRY_ENTRY = "registry_entry.json"


def head_repo(source: str | os.PathLike) -> tuple[str, str | None] | None:
    """The hub repo a head source names, if it names one.

    Args:
        source: ``hf-hub:owner/name[@revision]``, ``owner/name`` (when no such local path exists and it does not
            start with ``.``), or anything else (a local directory, a shipped head's name).

    Returns:
        ``(repo_id, revision)`` (revision None: not pinned); None for a local source.

    Raises:
        HubRepoIdError: an ``hf-hub:`` source that names no ``owner/name`` repo.

    Example:
        >>> head_repo("hf-hub:someone/heads@v1"), head_repo("someone/heads"), head_repo("./runs/head")
        (('someone/heads', 'v1'), ('someone/heads', None), None)
    """
    s = str(source)
    if s.startswith(HUB_PREFIX):
        return hub_repo(s)
    if re.fullmatch(r"[\w.-]+/[\w.-]+", s) and not Path(s).exists() and not s.startswith("."):
        return s, None
    return None


def resolve_head(source: str | os.PathLike, revision: str | None = None, token: str | None = None,
                 verify: bool = True) -> Path:
    """A local head directory for a head source.

    Args:
        source: a local directory (returned as it is), a shipped head's registry name (``rdino heads list``; a
            local path of that name wins), or a hub repo (:func:`head_repo`), downloaded into the Hugging Face
            cache.
        revision: the hub revision (branch, tag, commit); None: the source's ``@revision``, else the default
            branch.
        token: the Hugging Face token of a private repo.
        verify: check a downloaded head's files against its ``registry_entry.json`` (:func:`verify_pushed`).

    Returns:
        The directory.

    Raises:
        FileNotFoundError: a hub source this machine cannot fetch (no such repo, offline without a cached copy,
            gated without a token), or (``verify``) a snapshot without ``registry_entry.json``.
        ValueError: (``verify``) a file's sha256 is not the recorded one.

    Example:
        >>> resolve_head("rdino-surrogate-v2-s16d4-64m02-24task").joinpath("config.json").is_file()
        True
    """
    if not Path(source).exists() and (shipped := shipped_head_dir(str(source))) is not None:
        return shipped
    repo = head_repo(source)
    if repo is None:
        return Path(source)

    repo_id, pinned = repo
    try:
        path = Path(snapshot_download(repo_id, revision=revision or pinned, token=token))
    except Exception as e:  # no such repo, offline without a cached copy, gated without a token
        raise FileNotFoundError(
            f"{source!s} is neither a local model directory nor a hub repo this machine can fetch ({type(e).__name__}: "
            f"{str(e)[:300]}); pass a directory from rdino train, or check the repo id, --revision, $HF_TOKEN and "
            "HF_HUB_OFFLINE") from e
    if verify:
        verify_pushed(path)
    return path


def verify_pushed(path: Path) -> None:
    """Check that every file listed in a pushed head's ``registry_entry.json`` matches its recorded sha256.

    Args:
        path: the downloaded head's directory.

    Raises:
        FileNotFoundError: the directory has no ``registry_entry.json`` (not pushed by ``rdino heads push``).
        ValueError: the entry does not describe exactly one head, or a file's checksum differs.
    """
    entry_path = path / REGISTRY_ENTRY
    if not entry_path.is_file():
        raise FileNotFoundError(f"{path} has no {REGISTRY_ENTRY}: not a head pushed by `rdino heads push`, so its "
                                "files cannot be verified; push it with rdino, or load with verify=False "
                                "(hub.resolve_head) if you trust it")
    entries = json.loads(entry_path.read_text())
    if len(entries) != 1:
        raise ValueError(f"{entry_path} must describe one head, found {sorted(entries)}")
    (name, entry), = entries.items()
    bad = mismatched(path, entry["sha256"])
    if bad:
        raise ValueError(f"hub head {name!r} ({path}): checksum mismatch in {bad}; the download is corrupt or the "
                         "files were changed after the push: delete the cached snapshot and download again")
