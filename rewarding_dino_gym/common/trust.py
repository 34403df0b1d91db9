"""What an artefact may make this process run: nothing, unless the user says they trust it.

A head (``config.json``) or a dataset (``dataset.json``) is data, and opening one must be as safe as opening a
safetensors file. But a :class:`~rewarding_dino_gym.tasks.spec.TaskSpec` recorded in one names code: import paths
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
    """Whether ``module`` is one of :data:`TRUSTED_MODULES` or inside one.

    Args:
        module: a dotted module name.

    Returns:
        True for this package's own modules.

    Example:
        >>> is_trusted_module("rewarding_dino_gym.tasks.factory"), is_trusted_module("os")
        (True, False)
    """
    return any(module == m or module.startswith(m + ".") for m in TRUSTED_MODULES)


def check_code_reference(what: str, ref: str, origin: str | None, trusted: bool) -> None:
    """Refuse ``ref`` (an import path, a module-prefixed gymnasium id or an ``sb3:`` model) from an untrusted
    artefact ``origin`` unless it is this package's own.

    Args:
        what: the field that names it, for the error.
        ref: the code reference.
        origin: the artefact it was read from; None: the user's own code (always allowed).
        trusted: whether the user trusts the artefact (``trust_remote_code``).

    Raises:
        UntrustedCodeError: an untrusted artefact's reference to code outside :data:`TRUSTED_MODULES`, or to
            an ``sb3:`` model.

    Example:
        >>> check_code_reference("env", "rewarding_dino_gym.tasks.factory:make_metaworld_env", "head x", False)
        >>> check_code_reference("env", "evil:make", "head x", False)
        Traceback (most recent call last):
        ...
        rewarding_dino_gym.common.trust.UntrustedCodeError: env='evil:make' comes from head x and names code ...
    """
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

    Args:
        root: the artefact's folder.
        recorded: the path the artefact records.
        what: names the record (e.g. ``"stats.json shard path"``), for the error.

    Returns:
        ``root / recorded``.

    Raises:
        ValueError: the path is absolute or leaves ``root``.

    Example:
        >>> contained("model", "head.safetensors", "weights entry").as_posix()
        'model/head.safetensors'
        >>> contained("model", "../secret", "weights entry")
        Traceback (most recent call last):
        ...
        ValueError: weights entry '../secret' leaves 'model': an artefact may only name files inside its own ...
    """
    root_path = Path(root)
    rel = Path(str(recorded))
    path = root_path / rel
    if rel.is_absolute() or not path.resolve().is_relative_to(root_path.resolve()):
        raise ValueError(f"{what} {str(recorded)!r} leaves {str(root_path)!r}: an artefact may only name files "
                         "inside its own folder (the file is corrupt or was made to read elsewhere)")
    return path
