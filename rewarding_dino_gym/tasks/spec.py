"""One task interface for every env: :class:`TaskSpec` (how to make the env, what to learn, how to collect it).

Collection, training, the registered ids and the wrappers read a task only through its spec, so the catalogue's
Meta-World and pick-cube tasks (:func:`~.catalogue.catalogue`) and a user's own MuJoCo env (a task file, see
:meth:`TaskSpec.from_file`) take the same path. Everything a spec names is a string (an import path
``module:callable``, a registered gymnasium id, an ``info`` key), so a spec is plain JSON, is recorded in datasets
and model configs, and travels to worker processes by value.

Example:
    >>> import json
    >>> spec = TaskSpec(name="doc-reacher", env="Reacher-v5", seed_kwarg=None, prompts=("touch the red target",))
    >>> TaskSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    True
"""

from __future__ import annotations

import importlib
import json
from collections.abc import Callable, Mapping
from dataclasses import asdict, dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np

from rewarding_dino_gym.common.trust import check_code_reference
from rewarding_dino_gym.tasks.experts import CallablePolicy, SB3Expert, sb3_parts  # noqa: F401  (re-exported)
from rewarding_dino_gym.tasks.signals import TaskSignals, mujoco_position

SPLITS = ("train", "held_out")
# not recorded: where a spec was read from, and whether the user trusts that artefact's code (common.trust)
UNRECORDED = ("origin", "trusted")


def resolve(path: str, what: str) -> Any:
    """The object an import path names.

    Args:
        path: ``module:attr`` (``attr`` may be dotted: ``module:Class.method``).
        what: the spec field that holds it, for the error.

    Returns:
        The object (the module is imported).

    Raises:
        ValueError: ``path`` is not of that form.
        ImportError: the module cannot be imported.
        AttributeError: the module has no such attribute.

    Example:
        >>> resolve("rewarding_dino_gym.tasks.spec:TaskSpec.from_file", "env").__name__
        'from_file'
    """
    module, sep, attr = str(path).partition(":")
    if not sep or not module or not attr:
        raise ValueError(f"{what}={path!r} is not an import path; write 'package.module:callable'")
    try:
        obj: Any = importlib.import_module(module)
    except ImportError as e:
        raise ImportError(f"{what}={path!r}: cannot import {module!r} ({e}); install it or fix the path") from e
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise AttributeError(f"{what}={path!r}: {module!r} has no attribute {attr!r}")
        obj = getattr(obj, part)
    return obj


def _is_import_path(s: str) -> bool:
    head, sep, tail = s.partition(":")  # a gymnasium id ("ns/Name-v0", "module:ns/Name-v0") has a '/'
    return bool(sep) and bool(head) and bool(tail) and "/" not in s


@dataclass(frozen=True)
class TaskSpec:
    """Everything the pipeline needs to know about one task; JSON-able, recorded in datasets and heads.

    Attributes:
        name: the task's name (dataset shards, model configs and ``RewardingDINO/<name>-v0`` ids use it).
        prompts: goal texts used in training (the first is the wrapper's default); at least one.
        env: ``module:callable`` returning a gymnasium MuJoCo env (``env.unwrapped.model``/``.data``), or a
            registered gymnasium id.
        env_kwargs: keyword arguments for ``env``.
        seed_kwarg: the keyword ``env`` takes its seed by (``"seed"``); None: the env is seeded by one
            ``reset(seed=)`` after it is made (gymnasium ids always are).
        label: what the head learns to rank: ``"reward"`` (the env's own dense reward) or ``module:callable``,
            called as ``f(env)`` after each step (the state's progress, a float).
        success: the success test of the sparse base reward: ``"info:<key>"`` (a key of the step's ``info``) or
            ``module:callable``, ``f(env) -> bool``. Written into ``info["success"]`` by :meth:`make_env`.
        expert: the collection's expert: ``module:callable`` returning a policy (an object with
            ``get_action(obs)`` or a callable ``obs -> action``), or ``sb3:<ALGO>:<path.zip>`` (a saved
            Stable-Baselines3 model, acting deterministically); None: random episodes only.
        expert_kwargs: keyword arguments for the ``expert`` factory.
        tcp: the tool-centre point (deduplication cells): ``"attr:<name>"`` of ``env.unwrapped``, ``"site:<name>"``
            or ``"body:<name>"`` of the MuJoCo model, or ``module:callable`` ``f(env) -> xyz``.
        action_repeat: the random policy's action repeat (the paper's one collection hyperparameter per task).
        cameras / virtual_cameras / gripper_camera / rotate180: the task's views
            (:class:`~rewarding_dino_gym.rendering.spec.RenderSpec` fields; None: the collection's own); size,
            fast mode, mesh simplification and jitter bounds stay the collection's.
        held_out_prompts: paraphrases never used in training.
        split: ``"train"`` or ``"held_out"``.
        suite: which family the task belongs to (``metaworld``, ``pick_cube``, ``custom`` ...), informational.
        origin / trusted: not recorded. ``origin`` names the artefact a spec was read from (None: the user's own
            code or task file); an untrusted spec from an artefact resolves no code outside this package
            (:mod:`~rewarding_dino_gym.common.trust`; read one with :meth:`from_record`).

    Raises:
        ValueError: a field is malformed (empty name or prompts, an unknown split, ``action_repeat < 1``, a
            ``label``/``success``/``tcp``/``expert`` of none of its forms).

    Example:
        gymnasium's Reacher as a task: a registered id, its fingertip body as the TCP, a virtual top-down camera
        (it names none):

        >>> spec = TaskSpec(name="doc-reacher", env="Reacher-v5", seed_kwarg=None, prompts=("touch the red target",),
        ...                 tcp="body:fingertip", cameras=("top",), rotate180=(),
        ...                 virtual_cameras={"top": {"distance": 0.6, "elevation": -90.0}})
        >>> env = spec.make_env(seed=0)
        >>> obs, info = env.reset(seed=0)
        >>> spec.tcp_fn()(env).shape, spec.render_overrides()["cameras"]
        ((3,), ('top',))
        >>> env.close()
    """

    name: str
    env: str
    prompts: tuple[str, ...]
    env_kwargs: Mapping[str, Any] = field(default_factory=dict)
    seed_kwarg: str | None = "seed"
    label: str = "reward"
    success: str = "info:success"
    expert: str | None = None
    expert_kwargs: Mapping[str, Any] = field(default_factory=dict)
    tcp: str = "attr:tcp_center"
    action_repeat: int = 10
    cameras: tuple[str, ...] | None = None
    virtual_cameras: Mapping[str, Any] = field(default_factory=dict)
    gripper_camera: str | None = None
    rotate180: tuple[str, ...] | None = None
    held_out_prompts: tuple[str, ...] = ()
    split: str = "train"
    suite: str = "custom"
    origin: str | None = field(default=None, compare=False, repr=False)
    trusted: bool = field(default=True, compare=False, repr=False)

    def __post_init__(self) -> None:
        for name in ("prompts", "held_out_prompts"):
            object.__setattr__(self, name, tuple(str(p) for p in getattr(self, name)))
        for name in ("cameras", "rotate180"):
            if getattr(self, name) is not None:
                object.__setattr__(self, name, tuple(getattr(self, name)))
        object.__setattr__(self, "env_kwargs", dict(self.env_kwargs))
        object.__setattr__(self, "expert_kwargs", dict(self.expert_kwargs))
        object.__setattr__(self, "virtual_cameras", dict(self.virtual_cameras))
        self._check()

    def _check(self) -> None:
        if not self.name or "/" in self.name or " " in self.name:
            raise ValueError(f"task name {self.name!r} must be non-empty, without '/' or spaces (e.g. 'lift')")
        if not self.prompts:
            raise ValueError(f"task {self.name!r} has no prompts; give at least one goal text, e.g. ['lift the cube']")
        if self.split not in SPLITS:
            raise ValueError(f"task {self.name!r}: split must be one of {SPLITS}, got {self.split!r}")
        if int(self.action_repeat) < 1:
            raise ValueError(f"task {self.name!r}: action_repeat must be >= 1, got {self.action_repeat}")
        if self.label != "reward" and not _is_import_path(self.label):
            raise ValueError(f"task {self.name!r}: label={self.label!r}; use 'reward' or 'module:callable'")
        if not (self.success.startswith("info:") or _is_import_path(self.success)):
            raise ValueError(f"task {self.name!r}: success={self.success!r}; use 'info:<key>' or 'module:callable'")
        if self.tcp.split(":")[0] not in ("attr", "site", "body") and not _is_import_path(self.tcp):
            raise ValueError(f"task {self.name!r}: tcp={self.tcp!r}; use 'attr:<name>', 'site:<name>', "
                             "'body:<name>' or 'module:callable'")
        if self.expert is not None and not (self.expert.startswith("sb3:") or _is_import_path(self.expert)):
            raise ValueError(f"task {self.name!r}: expert={self.expert!r}; use 'module:callable' or "
                             "'sb3:<ALGO>:<path.zip>'")

    # ------------------------------------------------------------------------------------------- records
    def to_dict(self) -> dict[str, Any]:
        """The spec as a JSON-able dict (what datasets and heads record; ``origin``/``trusted`` left out).

        Returns:
            Field name -> value (tuples as lists).
        """
        d = asdict(self)
        for k in UNRECORDED:
            del d[k]
        for k in ("prompts", "held_out_prompts", "cameras", "rotate180"):
            d[k] = None if d[k] is None else list(d[k])
        return d

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TaskSpec:
        """A spec from the user's own dict (trusted); for one read from an artefact use :meth:`from_record`.

        Args:
            d: :class:`TaskSpec` fields (``to_dict``'s, or a task file's).

        Returns:
            The spec.

        Raises:
            ValueError: an unknown field (``origin``/``trusted`` included: a record cannot declare itself trusted)
                or a malformed one.
        """
        known = {f.name for f in fields(cls)} - set(UNRECORDED)  # a record cannot declare itself trusted
        unknown = sorted(set(d) - known)
        if unknown:
            raise ValueError(f"unknown task-spec field(s) {unknown}; known: {sorted(known)}")
        return cls(**dict(d))

    @classmethod
    def from_record(cls, d: Mapping[str, Any], origin: str, trust_remote_code: bool = False) -> TaskSpec:
        """A spec recorded in an artefact (a head's ``config.json``, a ``dataset.json``): its import paths resolve
        only if they are this package's own, unless ``trust_remote_code``.

        Args:
            d: the recorded fields.
            origin: the artefact's name (it appears in a refusal).
            trust_remote_code: resolve any code it names.

        Returns:
            The spec, carrying its origin and trust.

        Example:
            >>> spec = TaskSpec.from_record({"name": "x", "env": "evil:make", "prompts": ["go"]}, "head h")
            >>> spec.make_env()
            Traceback (most recent call last):
            ...
            rewarding_dino_gym.common.trust.UntrustedCodeError: task 'x': env='evil:make' comes from head h ...
        """
        return cls.from_dict(d).with_origin(origin, trust_remote_code)

    def with_origin(self, origin: str, trusted: bool) -> TaskSpec:
        """This spec as read from the artefact ``origin``, trusted or not (:mod:`~rewarding_dino_gym.common.trust`).

        Args:
            origin: the artefact's name.
            trusted: whether the user trusts its code.

        Returns:
            A copy (equal to this one: origin and trust are not compared).
        """
        return replace(self, origin=str(origin), trusted=bool(trusted))

    @classmethod
    def from_file(cls, path: str | Path) -> TaskSpec:
        """A task file: one JSON object of :class:`TaskSpec` fields (the user's own code: it resolves), checked
        whole (:meth:`check_names`) before anything uses it.

        Args:
            path: the JSON file.

        Returns:
            The spec.

        Raises:
            FileNotFoundError: no such file.
            ValueError: it is not valid JSON, has unknown or malformed fields, or names something that does not
                resolve (the message names the file).
        """
        p = Path(path)
        if not p.is_file():
            raise FileNotFoundError(f"task file {str(p)!r} not found")
        try:
            spec = cls.from_dict(json.loads(p.read_text()))
            spec.check_names()
        except (json.JSONDecodeError, TypeError, ValueError, ImportError, AttributeError, FileNotFoundError) as e:
            raise ValueError(f"task file {str(p)!r}: {e}") from e
        return spec

    def code_references(self) -> list[tuple[str, str]]:
        """Every field that names code: import paths, a module-prefixed gymnasium id (its module is imported), an
        ``sb3:`` model (unpickled).

        Returns:
            ``(field, reference)`` pairs.
        """
        refs = [("env", self.env)] if ":" in self.env else []
        refs += [(k, getattr(self, k)) for k in ("label", "success", "tcp") if self._names_callable(k)]
        return refs + ([("expert", self.expert)] if self.expert is not None else [])

    def _names_callable(self, what: str) -> bool:
        """Whether ``label``/``success``/``tcp`` is an import path, not one of its data forms."""
        value = getattr(self, what)
        data = {"label": value == "reward", "success": value.startswith("info:"),
                "tcp": value.partition(":")[0] in ("attr", "site", "body")}[what]
        return not data and _is_import_path(value)

    def check_trusted(self) -> None:
        """Refuse, before anything is imported, a spec from an untrusted artefact that names code outside this
        package.

        Raises:
            rewarding_dino_gym.common.trust.UntrustedCodeError: it does.
        """
        for what, ref in self.code_references():
            check_code_reference(f"task {self.name!r}: {what}", ref, self.origin, self.trusted)

    def check_names(self) -> None:
        """Check that every field that names something resolves: the env (a registered gymnasium id or an import
        path), the label, success, TCP and expert callables, the views. Imports the user's modules (only a
        trusted spec's).

        Raises:
            rewarding_dino_gym.common.trust.UntrustedCodeError: an untrusted spec names outside code.
            ValueError: the env is neither an import path nor a registered id, ``success="info:"`` names no key,
                or the views are not camera names.
            ImportError: a named module cannot be imported.
            AttributeError: a named module lacks the attribute.
            FileNotFoundError: an ``sb3:`` expert's model file is missing.
        """
        self.check_trusted()
        if _is_import_path(self.env):
            resolve(self.env, "env")
        else:
            module, sep, env_id = self.env.rpartition(":")
            if sep:
                resolve(f"{module}:__name__", "env")  # the module prefix registers the id when imported
            if env_id not in gym.registry:
                raise ValueError(f"task {self.name!r}: env={self.env!r} is neither an import path ('module:callable')"
                                 " nor a registered gymnasium id; import the package that registers it ('module:"
                                 "ns/Name-v0') or fix the id")
        for what in ("label", "success", "tcp"):
            if self._names_callable(what):
                resolve(getattr(self, what), what)
        if self.success.startswith("info:") and not self.success[len("info:"):]:
            raise ValueError(f"task {self.name!r}: success='info:' names no info key; write e.g. 'info:success'")
        if self.expert is not None and not self.expert.startswith("sb3:"):
            resolve(self.expert, "expert")
        elif self.expert is not None and not Path(sb3_parts(self.expert)[1]).is_file():
            raise FileNotFoundError(f"task {self.name!r}: expert={self.expert!r}: no saved model at that path")
        for what in ("cameras", "rotate180"):  # no camera rotated (rotate180=()) is fine; no camera at all is not
            views = getattr(self, what)
            if views is not None and ((what == "cameras" and not views) or
                                      not all(isinstance(v, str) and v for v in views)):
                raise ValueError(f"task {self.name!r}: {what}={list(views)!r} must be camera names, e.g. "
                                 "['gripperPOV', 'corner']")

    # ------------------------------------------------------------------------------------------- the env
    def make_env(self, seed: int | None = None, label_reward: bool = False, **kwargs: Any) -> Any:
        """The task's env, its randomness fixed by ``seed``, with ``info["success"]`` from :attr:`success`.

        Args:
            seed: the factory's ``seed_kwarg``, or the first ``reset(seed=)`` when the spec has none.
            label_reward: the reward is the label (the dense baseline; the same as the env's reward unless
                :attr:`label` is a callable).
            **kwargs: passed to the factory (or ``gym.make``) beside :attr:`env_kwargs` (e.g.
                ``max_episode_steps``).

        Returns:
            The env (in :class:`TaskSignals` when ``success`` or ``label`` is not the env's own).

        Raises:
            rewarding_dino_gym.common.trust.UntrustedCodeError: an untrusted spec names outside code.
        """
        kw = {**self.env_kwargs, **kwargs}
        self.check_trusted()
        if _is_import_path(self.env):
            factory = resolve(self.env, "env")
            env = factory(**kw, **({self.seed_kwarg: seed} if self.seed_kwarg else {}))
            seeded = self.seed_kwarg is not None
        else:
            env, seeded = gym.make(self.env, **kw), False
        if not seeded:
            env.reset(seed=None if seed is None else int(seed))
        if self.success != "info:success" or self.label != "reward":
            env = TaskSignals(env, self, dense=label_reward)
        return env

    def success_fn(self) -> Callable[[Any, dict[str, Any]], bool]:
        """The success test.

        Returns:
            ``f(env, info) -> bool``.
        """
        if self.success.startswith("info:"):
            key = self.success[len("info:"):]
            return lambda env, info: bool(info.get(key, False))
        self.check_trusted()
        test = resolve(self.success, "success")
        return lambda env, info: bool(test(env))

    def label_fn(self) -> Callable[[Any, float], float] | None:
        """The label, when :attr:`label` is a callable.

        Returns:
            ``f(env, reward) -> float``; None: the env's reward is the label.
        """
        if self.label == "reward":
            return None
        self.check_trusted()
        f = resolve(self.label, "label")
        return lambda env, reward: float(f(env))

    def tcp_fn(self) -> Callable[[Any], np.ndarray]:
        """The tool-centre point.

        Returns:
            ``f(env) -> xyz`` (float64 ``(3,)``).
        """
        kind, _, name = self.tcp.partition(":")
        if kind == "attr":
            return lambda env: np.asarray(getattr(env.unwrapped, name), np.float64).copy()
        if kind in ("site", "body"):
            return lambda env: mujoco_position(env, kind, name)
        self.check_trusted()
        f = resolve(self.tcp, "tcp")
        return lambda env: np.asarray(f(env), np.float64).copy()

    def make_expert(self) -> Any | None:
        """The expert, built from :attr:`expert` and :attr:`expert_kwargs`.

        Returns:
            An object with ``get_action(obs)``; None when the task has none.

        Example:
            >>> from rewarding_dino_gym import get_task
            >>> type(get_task("drawer-open-v3").make_expert()).__name__
            'SawyerDrawerOpenV3Policy'
        """
        if self.expert is None:
            return None
        self.check_trusted()
        if self.expert.startswith("sb3:"):
            return SB3Expert.load(self.expert)
        policy = resolve(self.expert, "expert")(**self.expert_kwargs)
        return policy if hasattr(policy, "get_action") else CallablePolicy(policy)

    def render_overrides(self) -> dict[str, Any]:
        """The :class:`~rewarding_dino_gym.rendering.spec.RenderSpec` fields this task fixes (its views).

        Returns:
            Field name -> value, for the fields the spec sets.
        """
        d: dict[str, Any] = {}
        for k in ("cameras", "gripper_camera", "rotate180"):
            if getattr(self, k) is not None:
                d[k] = getattr(self, k)
        if self.virtual_cameras:
            d["virtual_cameras"] = dict(self.virtual_cameras)
        return d
