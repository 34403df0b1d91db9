"""Saved policies to collect from (``rdino collect --policies TASK=REF --policy-episodes N``).

A reward head trained on random and scripted-expert episodes alone never sees the states a *learning* policy
visits, which is where a learned potential is used. A policy source rolls out such a policy: a Stable-Baselines3
checkpoint (``path.zip``, or ``sb3:<ALGO>:path.zip`` for another algorithm than PPO; e.g. the RL grid's committed
PPO checkpoints) or any ``module:callable`` returning a policy (an object with ``get_action(obs)``, or a callable
``obs -> action``). Collection hands over to random actions while the task is solved and back when it is not,
the switching the paper uses for experts
(:class:`~rewarding_dino_gym.collect.behaviour.ExpertSwitchPolicy`), and labels every state with the task's
analytic reward. ``dataset.json`` records each source: its reference, the file's sha256, and the share of
episodes collected from policies.

A policy is the user's own choice and loads as its library loads it: an SB3 ``.zip`` unpickles objects with
cloudpickle, so pass only files you trust. A dataset records its policies but never loads them again.

Example:
    >>> src = PolicySource.parse("pick-cube=rewarding_dino_gym.tasks.pick_cube:PickCubeExpert")
    >>> src.task, src.kind, src.sha256, type(src.load()).__name__
    ('pick-cube', 'callable', None, 'PickCubeExpert')
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rewarding_dino_gym.common.checksums import sha256
from rewarding_dino_gym.tasks.experts import CallablePolicy, SB3Expert, sb3_parts
from rewarding_dino_gym.tasks.spec import _is_import_path, resolve


@dataclass(frozen=True)
class PolicySource:
    """One saved policy for one task (make one with :meth:`parse`).

    Attributes:
        task: the task it acts in.
        ref: the reference as given (``path.zip``, ``sb3:<ALGO>:path.zip`` or ``module:callable``).
        sha256: the checkpoint's sha256; None for a callable.
    """

    task: str
    ref: str
    sha256: str | None = None

    @classmethod
    def parse(cls, entry: str) -> PolicySource:
        """A ``--policies`` entry, checked now: the file exists and its sha256 is taken, or the callable resolves.

        Args:
            entry: ``TASK=REF`` (REF: ``path.zip``, ``sb3:<ALGO>:path.zip`` or ``module:callable``).

        Returns:
            The source.

        Raises:
            ValueError: not of that form.
            FileNotFoundError: no checkpoint at the path.
            ImportError: the callable's module cannot be imported.
            AttributeError: its module lacks it.
        """
        task, sep, ref = str(entry).partition("=")
        if not sep or not task or not ref:
            raise ValueError(f"policy {entry!r}: write TASK=REF, e.g. window-close-v3=runs/ppo.zip or "
                             "reach=my_pkg.policies:make_policy")
        if ref.endswith(".zip") or ref.startswith("sb3:"):
            path = Path(sb3_parts(ref)[1])
            if not path.is_file():
                raise FileNotFoundError(f"policy {entry!r}: no saved model at {str(path)!r}")
            return cls(task, ref, sha256(path))
        if not _is_import_path(ref):
            raise ValueError(f"policy {entry!r}: REF must be an SB3 checkpoint (.zip) or 'module:callable'")
        resolve(ref, "policy")
        return cls(task, ref)

    @property
    def kind(self) -> str:
        """``"sb3"`` (a checkpoint) or ``"callable"``."""
        return "sb3" if self.sha256 is not None else "callable"

    def load(self) -> Any:
        """Load the policy.

        Returns:
            An object with ``get_action(obs)`` (an SB3 model acts deterministically).
        """
        if self.kind == "sb3":
            algo, path = sb3_parts(self.ref)
            return SB3Expert.load(f"sb3:{algo}:{path}")
        policy = resolve(self.ref, "policy")()
        return policy if hasattr(policy, "get_action") else CallablePolicy(policy)

    def record(self, out: str | os.PathLike) -> dict[str, Any]:
        """What ``dataset.json`` records of the source.

        Args:
            out: the dataset directory.

        Returns:
            ``{"ref": ...}``, with the checkpoint's ``file`` and ``sha256`` for SB3 (its path relative to
            ``out``: no machine's path).
        """
        if self.kind == "callable":
            return {"ref": self.ref}
        algo, path = sb3_parts(self.ref)
        rel = Path(os.path.relpath(Path(path).resolve(), Path(out).resolve())).as_posix()
        return {"ref": f"sb3:{algo}:{rel}", "file": Path(path).name, "sha256": self.sha256}


def parse_policies(entries: list[str], tasks: list[str], episodes: int) -> dict[str, list[PolicySource]]:
    """The policy sources of each task for ``--policies`` (tasks without any collect no policy episodes).

    Args:
        entries: ``TASK=REF`` entries.
        tasks: the collected tasks.
        episodes: ``--policy-episodes``; more than 0 needs at least one entry.

    Returns:
        Task -> its sources, in the order given.

    Raises:
        ValueError: an entry's task is not collected, episodes without entries, entries without episodes, or a
            malformed entry.
    """
    sources: dict[str, list[PolicySource]] = {}
    for src in (PolicySource.parse(e) for e in entries):
        if src.task not in tasks:
            raise ValueError(f"policy for {src.task!r}, which is not collected (tasks: {tasks}); add it to --tasks")
        sources.setdefault(src.task, []).append(src)
    if episodes > 0 and not sources:
        raise ValueError(f"--policy-episodes {episodes} but no --policies; give TASK=REF (a saved policy per task)")
    if sources and episodes == 0:
        raise ValueError("--policies given with --policy-episodes 0: say how many policy episodes per task")
    return sources
