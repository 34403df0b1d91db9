"""Encoder families as plug-ins: one module each (:mod:`.dinov3`, :mod:`.dinov2`), registered here.

A family module defines one :class:`~.base.EncoderFamily` (``FAMILY``): its timm model names, published weight
formats, surrogate rules, hub ids and default weights source. Adding a family is one module and one entry in
:data:`FAMILIES`; nothing else in the library names a family.

Example:
    >>> family_of("vit_small_patch14_dinov2.lvd142m").title
    'DINOv2'
    >>> sorted(FAMILIES)
    ['dinov2', 'dinov3']
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

from rewarding_dino_gym.model.families import dinov2, dinov3
from rewarding_dino_gym.model.families.base import (
    EncoderFamily,
    LoadReport,
    WeightsFormatError,
    check_image_size,
    load_into,
)

__all__ = ["FAMILIES", "DEFAULT_FAMILY", "LEGACY_FAMILY", "EncoderFamily", "LoadReport", "WeightsFormatError",
           "UnknownEncoderError", "family_of", "get_family", "load_weights", "check_image_size", "env_weights"]

FAMILIES: dict[str, EncoderFamily] = {f.name: f for f in (dinov3.FAMILY, dinov2.FAMILY)}
#: the family of the default encoder (``EncoderSpec()``, ``rdino embed`` without ``--encoder``)
DEFAULT_FAMILY = dinov3.FAMILY.name
#: what a record made before families existed means (0.2's and early 0.3's configs and caches): their one encoder
LEGACY_FAMILY = dinov3.FAMILY.name


class UnknownEncoderError(ValueError):
    """A model name no family owns, or a family name that is not registered."""


def get_family(name: str) -> EncoderFamily:
    """The registered family called ``name``.

    Args:
        name: a family id (``dinov3``, ``dinov2``), as records carry it.

    Returns:
        The family.

    Raises:
        UnknownEncoderError: no family of that name is registered in :data:`FAMILIES`.

    Example:
        >>> get_family("dinov3").default_model
        'vit_small_patch16_dinov3.lvd1689m'
    """
    if name not in FAMILIES:
        raise UnknownEncoderError(f"unknown encoder family {name!r}; registered: {sorted(FAMILIES)} (a new family is "
                                  "one module in rewarding_dino_gym/model/families/ and one entry in FAMILIES)")
    return FAMILIES[name]


def family_of(model: str) -> EncoderFamily:
    """The family that owns a timm model name.

    Args:
        model: a timm model name, with or without its ``.tag`` (``vit_small_patch16_dinov3.lvd1689m``).

    Returns:
        The first registered family whose ``model_pattern`` matches the name.

    Raises:
        UnknownEncoderError: no family owns the name.
    """
    owners = [f for f in FAMILIES.values() if f.owns(model)]
    if not owners:
        known = "; ".join(f"{f.title}: {f.model_pattern} (default {f.default_model})" for f in FAMILIES.values())
        raise UnknownEncoderError(f"no encoder family owns the timm model {model!r}; families: {known}. Use one of "
                                  "their models, or add a family (rewarding_dino_gym/model/families/)")
    return owners[0]


def default_family() -> EncoderFamily:
    """The family of the default encoder.

    Returns:
        The family :data:`DEFAULT_FAMILY` names (DINOv3).
    """
    return FAMILIES[DEFAULT_FAMILY]


def load_weights(family: EncoderFamily, model: torch.nn.Module, source: str | Path, name: str) -> LoadReport:
    """Load a weights source in any of a family's formats into a timm model, strictly.

    Args:
        family: the encoder's family (its formats are tried in order).
        model: the timm model, built with the checkpoint's architecture.
        source: a file, a directory holding one, ``hf-hub:owner/name[@revision]`` or ``torch-hub``
            (:mod:`.base` lists the sources).
        name: the model's timm name (for messages and the hub ids).

    Returns:
        What the load did: the format, the file, the keys dropped on purpose.

    Raises:
        WeightsFormatError: the source is in none of the family's formats (another registered family's weights
            are named as such), or does not fit the model.
        FileNotFoundError: the source is no weights file and no directory holding exactly one.
    """
    others = tuple(f for f in FAMILIES.values() if f is not family)
    return load_into(family, model, source, name, others)


def env_weights(family: EncoderFamily) -> str | None:
    """The family's weights source from its environment variable.

    Args:
        family: the encoder's family; its ``weights_env_var`` (``RDINO_DINOV3_WEIGHTS``, ...) is read.

    Returns:
        The variable's value, None when it is unset or empty.
    """
    return os.environ.get(family.weights_env_var) or None
