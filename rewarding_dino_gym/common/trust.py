"""What an artefact may make this process run: nothing, unless the user says they trust it.

A head (``config.json``) or a dataset (``dataset.json``) is data, and opening one must be as safe as opening a
safetensors file. But a :class:`~.task_spec.TaskSpec` recorded in one names code: import paths
(``module:callable``, resolved and called with the record's own keyword arguments), a gymnasium id behind a
module prefix (``module:ns/Name-v0`` imports ``module``), or a saved Stable-Baselines3 model
(``sb3:<ALGO>:<path.zip>``, whose loading unpickles objects with cloudpickle). So a spec read from an artefact
carries the artefact's name (``origin``) and whether the user trusts it; untrusted, it resolves only what this
package itself provides (:data:`TRUSTED_MODULES`: the catalogue's Meta-World and pick-cube tasks, the robosuite
tasks) and registered gymnasium ids, and refuses anything else with :class:`UntrustedCodeError` before importing
it. The opt-in follows transformers' ``trust_remote_code``: ``trust_remote_code=True`` on the call, or
``--trust-remote-code`` on the CLI. A task file the user passes, or a spec built in the user's own code, is the
user's code and always resolves.

Paths recorded in an artefact (shard files, weights entries) are resolved inside the artefact's folder by
:func:`contained`: an absolute path or a ``..`` that leaves it is refused.
"""

from __future__ import annotations

import os
from pathlib import Path

# Modules whose import paths resolve from any artefact: this package's own task and env modules.
TRUSTED_MODULES = ("rewarding_dino_gym",)
TRUST_FLAG = "trust_remote_code=True (CLI: --trust-remote-code)"


class UntrustedCodeError(PermissionError):
    """An artefact names code outside :data:`TRUSTED_MODULES` and the user has not said they trust it."""


def is_trusted_module(module: str) -> bool:
    return any(module == m or module.startswith(m + ".") for m in TRUSTED_MODULES)


def check_code_reference(what: str, ref: str, origin: str | None, trusted: bool) -> None:
    """Refuse ``ref`` (an import path, a module-prefixed gymnasium id or an ``sb3:`` model) from an untrusted
    artefact ``origin`` unless it is this package's own. ``what`` names the field, for the error."""
    if trusted or origin is None:
        return
    if ref.startswith("sb3:"):
        reason = "a saved Stable-Baselines3 model (loading it unpickles objects, which can run any code)"
    else:
        module = ref.partition(":")[0]
        if is_trusted_module(module):
            return
        reason = f"code (importing {module!r} runs it)"
    raise UntrustedCodeError(
        f"{what}={ref!r} comes from {origin} and names {reason}; it is not resolved unless you trust that file. "
        f"If you do, pass {TRUST_FLAG}; by default only registered gymnasium ids and {TRUSTED_MODULES[0]}'s own "
        "task modules resolve from an artefact")


def contained(root: str | os.PathLike, recorded: str | os.PathLike, what: str) -> Path:
    """``root / recorded``, refused when the recorded path is absolute or leaves ``root`` (``..``, a link out).

    ``what`` names the record (e.g. ``"stats.json shard path"``), for the error.
    """
    root_path = Path(root)
    rel = Path(str(recorded))
    path = root_path / rel
    if rel.is_absolute() or not path.resolve().is_relative_to(root_path.resolve()):
        raise ValueError(f"{what} {str(recorded)!r} leaves {str(root_path)!r}: an artefact may only name files "
                         "inside its own folder (the file is corrupt or was made to read elsewhere)")
    return path
