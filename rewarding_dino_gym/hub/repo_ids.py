"""Hub repo ids in weight and head sources: ``hf-hub:owner/name[@revision]``, parsed in one place."""

from __future__ import annotations

import re

HUB_PREFIX = "hf-hub:"


class HubRepoIdError(ValueError):
    """A source that starts with ``hf-hub:`` but names no ``owner/name`` repo."""


def hub_repo(source: str) -> tuple[str, str | None] | None:
    """Parse a hub repo id.

    Args:
        source: a weights or head source.

    Returns:
        ``("owner/name", revision)`` for ``hf-hub:owner/name[@revision]`` (revision None when not pinned); None
        for a source without the ``hf-hub:`` prefix.

    Raises:
        HubRepoIdError: the source starts with ``hf-hub:`` but names no ``owner/name`` repo.

    Example:
        >>> hub_repo("hf-hub:facebook/dinov2-small@main"), hub_repo("weights/model.safetensors")
        (('facebook/dinov2-small', 'main'), None)
    """
    if not source.startswith(HUB_PREFIX):
        return None
    repo, _, rev = source[len(HUB_PREFIX):].partition("@")
    if not re.fullmatch(r"[\w.-]+/[\w.-]+", repo):
        raise HubRepoIdError(f"{source!r} is not a hub repo id; write hf-hub:owner/name or "
                                 "hf-hub:owner/name@revision")
    return repo, rev or None
