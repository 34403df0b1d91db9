"""What builds an image encoder, as a record: :class:`EncoderSpec` (timm name and so family, weights source, image
size, seed, build arguments; once built its fingerprint, weights format, surrogate recipe). It travels whole in
model configs, feature caches, presets and reports."""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field, fields
from typing import TYPE_CHECKING, Any

import torch

from rewarding_dino_gym.common.defaults import DEFAULT_IMAGE_SIZE
from rewarding_dino_gym.model.families import (
    LEGACY_FAMILY,
    EncoderFamily,
    check_image_size,
    default_family,
    family_of,
    get_family,
)

if TYPE_CHECKING:  # encoders imports this module: the type only, for annotations
    from rewarding_dino_gym.model.encoders import ImageEncoder

DEFAULT_ENCODER = default_family().default_model
#: the default family's weights variable; each family has its own (``EncoderFamily.weights_env_var``)
ENCODER_WEIGHTS_ENV_VAR = default_family().weights_env_var
#: the encoder's arithmetic a record may name, what a head binds to: the float32 module. The precision a run computes
#: its tokens in (bf16 autocast, ONNX Runtime int8: :data:`~.precision.ENCODER_NUMERICS`) approximates it and is
#: recorded where tokens are kept (a feature cache's ``precision``), not here: a head trained on fp32 tokens runs
#: under int8 or bf16 inference. A genuinely other arithmetic (another model) would add its own name.
NUMERICS: tuple[str, ...] = ("fp32",)
#: the weights format of a seeded random-init encoder
SURROGATE_FORMAT = "surrogate"


def legacy_format(weights: str | None) -> str | None:
    """The weights format a record made before formats were recorded implies.

    Args:
        weights: the record's weights source.

    Returns:
        ``surrogate`` for ``random``, ``timm`` for ``hub``; None for a file (its format was not recorded).
    """
    return {"random": SURROGATE_FORMAT, "hub": "timm"}.get(str(weights))


@dataclass(frozen=True)
class EncoderSpec:
    """An image encoder's identity, as every derived artifact records it (a head's ``config.json`` and a feature
    cache's ``cache.json`` under the key ``encoder``): what to build (``name``, ``weights``, ``image_size``,
    ``seed``, ``model_kwargs``) and what was built (``fingerprint``, ``surrogate``, ``surrogate_recipe``,
    ``embed_dim``, ``patch_size``, ``format``; None until built).

    Attributes:
        name: the timm model name (its family follows from it).
        weights: the weights source (``hub``, ``hf-hub:owner/name``, ``torch-hub``, a file or directory,
            ``random``; the module doc lists them).
        image_size: the image side, a multiple of the patch size.
        seed: seeds the random-init surrogate.
        model_kwargs: timm build arguments (``{"depth": 4}``).
        fingerprint: the built encoder's :attr:`ImageEncoder.fingerprint`; None until built.
        surrogate: whether the weights are the seeded random init; None until built.
        surrogate_recipe: the family's surrogate recipe version (surrogates only).
        embed_dim: the token width; None until built.
        patch_size: the patch side; None until built.
        family: the family id (``dinov3``, ``dinov2``); None: the one that owns ``name``.
        format: the weights' format (``timm``, ``meta``, ``transformers``, ``torch-hub``, ``surrogate``); None
            until built (or a record of a file from before formats were recorded).
        numerics: the encoder's arithmetic (one of :data:`NUMERICS`).

    ``family`` follows from ``name`` (:func:`~.families.family_of`); a record read back (:meth:`from_dict`) that
    names none is of the legacy family (DINOv3: the one encoder before families), and a family that does not own
    the name is an error, never a re-interpretation. ``numerics``: the encoder's arithmetic (``fp32``: timm's
    float32 module); bf16 autocast and int8 (ONNX Runtime) approximate the same model's tokens and are a run's
    precision (:attr:`ImageEncoder.precision`), recorded by the caches as ``precision``, not a numerics.

    The one place an encoder is rebuilt from a record: :meth:`build`, which checks the fingerprint when the
    record has one.

    Raises:
        ValueError: ``family`` is not the family that owns ``name``, or ``image_size`` is not a multiple of the
            patch size.
        UnknownEncoderError: no family owns ``name``, or ``family`` is not registered.

    Example:
        >>> spec = EncoderSpec(weights="random", image_size=32, model_kwargs={"depth": 1})
        >>> EncoderSpec.from_dict(spec.to_dict()) == spec, spec.family
        (True, 'dinov3')
    """

    name: str = DEFAULT_ENCODER
    weights: str = "random"
    image_size: int = DEFAULT_IMAGE_SIZE
    seed: int = 0
    model_kwargs: dict[str, Any] = field(default_factory=dict)
    fingerprint: str | None = None
    surrogate: bool | None = None
    surrogate_recipe: int | None = None
    embed_dim: int | None = None
    patch_size: int | None = None
    family: str | None = None
    format: str | None = None
    numerics: str = NUMERICS[0]

    def __post_init__(self) -> None:
        owner = family_of(self.name)
        if self.family is None:
            object.__setattr__(self, "family", owner.name)
        elif get_family(self.family) is not owner:
            raise ValueError(f"the record says encoder family {self.family!r}, but {self.name} is a {owner.title} "
                             f"model: a record is never re-read as another family; fix the record's name or family")
        check_image_size(owner, self.name, int(self.image_size))

    @property
    def encoder_family(self) -> EncoderFamily:
        """The :class:`~.families.base.EncoderFamily` that ``family`` names."""
        return get_family(str(self.family))

    def to_dict(self) -> dict[str, Any]:
        """The spec as records hold it (:meth:`from_dict` reads it back).

        Returns:
            Every field, ``model_kwargs`` copied.
        """
        return {k: (dict(v) if isinstance(v, dict) else v) for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> EncoderSpec:
        """A recorded spec; one written before families, formats and numerics were recorded reads as the legacy
        family (DINOv3), its weights format implied by its source, and fp32.

        Args:
            d: the record (``config["encoder"]``, ``cache.json["encoder"]``); unknown keys are ignored.

        Returns:
            The spec.

        Raises:
            ValueError: the record's family is not the one that owns its name (never re-read as another family).
        """
        known = {f.name for f in fields(cls)}
        rec = {k: v for k, v in d.items() if k in known}
        rec.setdefault("family", LEGACY_FAMILY)
        rec.setdefault("format", legacy_format(rec.get("weights")))
        rec.setdefault("numerics", NUMERICS[0])
        return cls(**rec)

    def label(self) -> str:
        """The spec in one phrase for messages.

        Returns:
            Family, name, format, weights, numerics and fingerprint, e.g. ``DINOv3 vit_small_patch16_dinov3.lvd1689m
            (surrogate format, weights 'random', fp32, fingerprint ...)``.
        """
        return (f"{self.encoder_family.title} {self.name} ({self.format or 'format not recorded'} format, weights "
                f"{self.weights!r}, {self.numerics}, fingerprint {self.fingerprint or 'not yet built'})")

    def tokens_key(self) -> tuple[Any, ...]:
        """What decides the tokens: two specs with equal keys embed alike (the weights' source path may differ).

        Returns:
            ``(family, name, image_size, model_kwargs as sorted JSON, fingerprint, numerics)``.
        """
        return (self.family, self.name, int(self.image_size), json.dumps(self.model_kwargs, sort_keys=True),
                self.fingerprint, self.numerics)

    def build(self, device: str | torch.device | None = "cpu", bf16: bool = False,
              weights: str | None = None, check: bool = True, precision: str | None = None) -> ImageEncoder:
        """Build the encoder this spec names.

        Args:
            device: where it runs (``None``/``"auto"``: CUDA when present).
            bf16: run it under bfloat16 autocast.
            weights: overrides the recorded source: this machine's copy of the same weights.
            check: with a recorded fingerprint, refuse an encoder whose weights differ.
            precision: what it runs in (:attr:`ImageEncoder.precision`); None: ``bf16`` decides.

        Returns:
            The encoder.

        Raises:
            ValueError: the spec's numerics are not built by this library, or (``check``) the rebuilt encoder's
                fingerprint is not the recorded one.

        Warns:
            SurrogateEncoderWarning: the weights are ``random`` (the seeded surrogate).

        Example:
            >>> import warnings
            >>> spec = EncoderSpec(weights="random", image_size=32, model_kwargs={"depth": 1})
            >>> with warnings.catch_warnings():
            ...     warnings.simplefilter("ignore")  # the random-init surrogate warns
            ...     recorded = spec.build().spec
            ...     recorded.build().fingerprint == recorded.fingerprint
            True
        """
        from rewarding_dino_gym.model.encoders import ImageEncoder  # that module imports this one

        if self.numerics not in NUMERICS:
            raise ValueError(f"{self.label()}: numerics {self.numerics!r} is not built by this library (it builds "
                             f"{list(NUMERICS)}): upgrade rewarding_dino_gym, or re-embed with an fp32 encoder")
        enc = ImageEncoder(self.name, weights or self.weights, self.image_size, seed=self.seed, device=device,
                           bf16=bf16, model_kwargs=self.model_kwargs, precision=precision)
        if check and self.fingerprint and enc.fingerprint != self.fingerprint:
            raise ValueError(f"the encoder rebuilt from its record, {enc.spec.label()}, is not the recorded "
                             f"{self.label()}: the weights changed; re-embed (rdino embed) or point weights= at the "
                             "recorded encoder's weights")
        return enc
