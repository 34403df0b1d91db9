"""Hub repo ids in weight and head sources: ``hf-hub:owner/name[@revision]``, parsed in one place."""

from __future__ import annotations

import re

HUB_PREFIX = "hf-hub:"


class HubRepoIdError(ValueError):
    """A source that starts with ``hf-hub:`` but names no ``owner/name`` repo."""


def hub_repo(source: str) -> tuple[str, str | None] | None:
    """``("owner/name", revision)`` for ``hf-hub:owner/name[@revision]``, else None."""
    if not source.startswith(HUB_PREFIX):
        return None
    repo, _, rev = source[len(HUB_PREFIX):].partition("@")
    if not re.fullmatch(r"[\w.-]+/[\w.-]+", repo):
        raise HubRepoIdError(f"{source!r} is not a hub repo id; write hf-hub:owner/name or "
                                 "hf-hub:owner/name@revision")
    return repo, rev or None
