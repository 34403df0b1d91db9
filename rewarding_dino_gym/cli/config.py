"""A stage's CLI generated from its config dataclass: every field a flag, every default written once (the field's).

The flag is ``--field-name`` (``positional=`` fields are positional arguments; fields without a default are
required); the help text is the field's entry in the class docstring's ``Attributes:`` section, with the default
shown; ``Literal[...]`` types become ``choices``, ``bool`` a ``--x/--no-x`` pair, ``tuple``/``list`` types
``nargs="+"``, ``dict`` a JSON object, ``X | None`` an optional ``X``. A field's ``metadata`` may add ``flags``
(extra spellings, e.g. ``("--encoder",)``), ``deprecated_flags`` (old spellings, accepted with a note on
stderr and a ``DeprecationWarning``; hidden from ``--help``), ``choices`` (computed ones, e.g. the preset names) or
``help``. A default of None is not shown (the help says what None means). A
nested dataclass field (``render``) is flattened: its own fields become flags (their defaults taken from the outer
default), and :func:`config_from_args` rebuilds it.

Example:
    >>> from dataclasses import dataclass
    >>> @dataclass
    ... class Cfg:
    ...     '''Attributes:
    ...         k: components kept.
    ...     '''
    ...     k: int = 32
    >>> import argparse
    >>> p = argparse.ArgumentParser(); add_config_arguments(p, Cfg)
    >>> config_from_args(Cfg, p.parse_args(["--k", "8"]))
    Cfg(k=8)
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import re
import sys
import types
import warnings
from pathlib import Path
from typing import Any, Literal, Union, get_args, get_origin, get_type_hints

_MISSING = dataclasses.MISSING


def field_docs(cls: type) -> dict[str, str]:
    """A config dataclass's field help, from its docstring's Google-style ``Attributes:`` section.

    One ``name: text`` entry per field (continuation lines indented deeper); ``a / b: text`` documents both. The
    section ends at the first line indented less than its entries (the next section's header).

    Args:
        cls: the dataclass.

    Returns:
        Field name -> its help text, its reST markup (double backquotes, cross-reference roles) made plain text;
        ``{}`` without the section.

    Example:
        >>> from dataclasses import dataclass
        >>> @dataclass
        ... class Cfg:
        ...     '''Attributes:
        ...         k: components
        ...             kept.
        ...         lo / hi: the ``range``.
        ...     '''
        ...     k: int = 32
        ...     lo: int = 0
        ...     hi: int = 1
        >>> field_docs(Cfg)
        {'k': 'components kept.', 'lo': 'the range.', 'hi': 'the range.'}
    """
    doc = cls.__doc__ or ""
    m = re.search(r"^\s*Attributes:\s*$(.*)", doc, flags=re.M | re.S)
    if not m:
        return {}
    out: dict[str, str] = {}
    names: list[str] = []
    indent = None
    for line in m.group(1).splitlines():
        if not line.strip():
            continue
        lead = len(line) - len(line.lstrip())
        entry = re.match(r"\s*([\w ,/]+):\s*(.*)", line)
        if indent is None and entry:
            indent = lead
        if lead < (indent or 0):
            break  # the section ended (e.g. Example:)
        if entry and lead == indent:
            names = [n.strip() for n in re.split(r"[,/]", entry.group(1))]
            for n in names:
                out[n] = entry.group(2).strip()
        else:
            for n in names:
                out[n] += " " + line.strip()
    return {k: _plain(v) for k, v in out.items()}


def _plain(text: str) -> str:
    """reST markup out of a help line: ``x`` -> x, :mod:`.x` / :func:`~.a.x` -> x."""
    text = re.sub(r":\w+:`~?\.?([^`]+)`", r"\1", text)
    return text.replace("``", "")


def _default(f: dataclasses.Field) -> Any:
    if f.default is not _MISSING:
        return f.default
    if f.default_factory is not _MISSING:  # type: ignore[misc]
        return f.default_factory()  # type: ignore[misc]
    return _MISSING


def _strip_optional(tp: Any) -> Any:
    if get_origin(tp) in (Union, types.UnionType):
        args = [a for a in get_args(tp) if a is not type(None)]
        if len(args) == 1:
            return args[0]
    return tp


def _json_object(text: str) -> dict:
    try:
        value = json.loads(text)
    except json.JSONDecodeError as e:
        raise argparse.ArgumentTypeError(f"{text!r} is not JSON ({e}); e.g. '{{\"depth\": 4}}'") from e
    if not isinstance(value, dict):
        raise argparse.ArgumentTypeError(f"{text!r} must be a JSON object, e.g. '{{\"depth\": 4}}'")
    return value


def _argparse_kwargs(tp: Any) -> dict[str, Any]:
    tp = _strip_optional(tp)
    origin = get_origin(tp)
    if origin is Literal:
        return {"choices": list(get_args(tp)), "type": type(get_args(tp)[0])}
    if tp is bool:
        return {"action": argparse.BooleanOptionalAction}
    if origin in (tuple, list):
        item = get_args(tp)[0] if get_args(tp) else str
        return {"nargs": "+", "type": _strip_optional(item)}
    if tp is dict or origin is dict:
        return {"type": _json_object}
    if tp in (int, float, str, Path):
        return {"type": tp}
    raise TypeError(f"config_cli cannot make a flag for type {tp!r}")


class _DeprecatedFlag(argparse.Action):
    """An old spelling of a flag: stores into the new one's ``dest``, saying on stderr (and as a
    ``DeprecationWarning``) which flag replaces it."""

    def __init__(self, option_strings: list[str], dest: str, new: str = "", **kwargs: Any) -> None:
        self.new = new
        super().__init__(option_strings, dest, **kwargs)

    def __call__(self, parser: argparse.ArgumentParser, namespace: argparse.Namespace, values: Any,
                 option_string: str | None = None) -> None:
        text = f"{option_string} is deprecated and will be removed in 0.4: use {self.new}"
        print(f"{parser.prog}: {text}", file=sys.stderr)
        warnings.warn(text, DeprecationWarning, stacklevel=2)
        setattr(namespace, self.dest, values)


def _is_config(tp: Any) -> bool:
    return dataclasses.is_dataclass(_strip_optional(tp)) and isinstance(_strip_optional(tp), type)


def add_config_arguments(p: argparse.ArgumentParser, cls: type, positional: tuple[str, ...] = (),
                         skip: tuple[str, ...] = (), defaults: Any = None) -> None:
    """Add one argument per field of a config dataclass to a parser (see the module doc).

    Args:
        p: the parser.
        cls: the config dataclass.
        positional: fields that become positional arguments (optional ones when they have a default).
        skip: fields that get no argument (they keep their defaults).
        defaults: an instance whose values are shown and used as defaults (a nested config's outer default);
            None: the fields' own.

    Raises:
        TypeError: a field's type has no flag form, or a ``deprecated_flags`` field is a switch (only flags that
            take a value can be renamed).
    """
    hints, docs = get_type_hints(cls), field_docs(cls)
    for f in dataclasses.fields(cls):
        if f.name in skip or not f.init:
            continue
        tp, default = hints[f.name], (getattr(defaults, f.name) if defaults is not None else _default(f))
        if _is_config(tp):
            add_config_arguments(p, _strip_optional(tp), skip=tuple(f.metadata.get("skip", ())), defaults=default)
            continue
        kw = _argparse_kwargs(tp)
        if "choices" in f.metadata:
            kw["choices"] = list(f.metadata["choices"])
        help_text = f.metadata.get("help") or docs.get(f.name, "")
        if isinstance(default, tuple):
            default = list(default)
        if f.name in positional:
            if default is not _MISSING:  # an optional positional: argparse's nargs="?" with the field's default
                kw.update(nargs="?", default=default)
            p.add_argument(f.name, help=help_text, **kw)
            continue
        flags = [f"--{f.name.replace('_', '-')}", *f.metadata.get("flags", ())]
        if default is _MISSING:
            kw["required"] = True
        else:
            kw["default"] = default
            if default is not None:  # None's meaning is the help text's to say ("None: the preset's")
                help_text += " (default: %(default)s)"
        p.add_argument(*flags, dest=f.name, help=help_text.replace("%", "%%").replace("%%(default)s", "%(default)s"),
                       **kw)
        for old in f.metadata.get("deprecated_flags", ()):
            if kw.get("action") is not None:
                raise TypeError(f"deprecated_flags of {f.name!r}: only flags that take a value can be renamed")
            extra = {k: v for k, v in kw.items() if k in ("type", "nargs", "choices")}
            p.add_argument(old, dest=f.name, action=_DeprecatedFlag, new=flags[0], help=argparse.SUPPRESS,
                           default=argparse.SUPPRESS, **extra)


def config_from_args(cls: type, args: argparse.Namespace, defaults: Any = None, **overrides: Any) -> Any:
    """A config dataclass built from parsed flags.

    Args:
        cls: the config dataclass.
        args: the parsed flags (:func:`add_config_arguments`' arguments).
        defaults: an instance whose values fields without a flag keep (else their own defaults).
        **overrides: field values that win over the flags.

    Returns:
        The config (nested configs rebuilt; lists become tuples where the type says so).
    """
    hints = get_type_hints(cls)
    values: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        if not f.init:
            continue
        tp = hints[f.name]
        if _is_config(tp):
            outer = getattr(defaults, f.name) if defaults is not None else _default(f)
            values[f.name] = config_from_args(_strip_optional(tp), args, None if outer is _MISSING else outer)
            continue
        if not hasattr(args, f.name):
            if defaults is not None:
                values[f.name] = getattr(defaults, f.name)
            continue  # else: the field's own default
        value = getattr(args, f.name)
        if isinstance(value, list) and get_origin(_strip_optional(tp)) is tuple:
            value = tuple(value)
        values[f.name] = value
    values.update(overrides)
    return cls(**values)


__all__ = ["add_config_arguments", "config_from_args", "field_docs"]
