"""``RewardModelConfig``: everything that rebuilds a :class:`~.reward_model.RewardModel` apart from the head weights,
and the checks that bind a head to the encoder it was trained on (:class:`EncoderMismatchError`).

Split from :mod:`.reward_model` (which re-exports all of it) to keep that module about inference and files.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from typing import Any

from rewarding_dino_gym._deprecated import warn_deprecated
from rewarding_dino_gym.model.encoders import DEFAULT_TEXT_ENCODER, EncoderSpec
from rewarding_dino_gym.model.ensemble import EnsembleConfig
from rewarding_dino_gym.model.head import HeadConfig
from rewarding_dino_gym.model.provenance import LEGACY_ENCODER_FIELDS, TrainingRecord, upgrade_config
from rewarding_dino_gym.rendering.spec import RenderSpec


class EncoderMismatchError(ValueError):
    """A head was asked to run on an encoder other than the one it was trained on."""


def recorded_recipe(config: RewardModelConfig) -> int | None:
    """The surrogate recipe a config's head was trained on.

    Args:
        config: the head's config.

    Returns:
        The recorded recipe version (1 for configs older than recipe versions); None: the head was not trained on
        the surrogate.
    """
    if not config.encoder.surrogate:
        return None
    return config.encoder.surrogate_recipe or 1


def check_surrogate_recipe(config: RewardModelConfig) -> None:
    """Refuse, before building anything, a surrogate head made with another surrogate recipe than this library's.

    Args:
        config: the head's config.

    Raises:
        EncoderMismatchError: the head was trained on a surrogate of another recipe version (the message says why
            a withdrawn recipe cannot load, and the fix).
    """
    recipe = recorded_recipe(config)
    if recipe is not None and recipe != config.encoder.encoder_family.surrogate_recipe:
        raise EncoderMismatchError(surrogate_mismatch_message(config, None))


def surrogate_mismatch_message(config: RewardModelConfig, rebuilt: str | None) -> str:
    spec, recipe = config.encoder, recorded_recipe(config)
    family = spec.encoder_family
    current = family.surrogate_recipe
    what = (f"{family.title} surrogate recipe v{recipe}, this library builds recipe v{current}" if recipe != current
            else f"{family.title} surrogate recipe v{recipe} (the same as this library's)")
    got = f" rebuilt to fingerprint {rebuilt}" if rebuilt else ""
    hint = family.withdrawn_recipes.get(recipe) or ("the surrogate was rebuilt differently (another seed, timm "
                                                    "architecture or build arguments)")
    return (f"this head was trained on the seeded SURROGATE encoder ({spec.name}, seed {spec.seed}, "
            f"fingerprint {spec.fingerprint}) made with {what}; the surrogate{got} is not the encoder the "
            f"head knows: {hint}. Use a head trained on recipe v{current} (the shipped default is), or "
            "retrain this one on the current surrogate (rdino embed + rdino train)")


def encoder_mismatch_message(want: EncoderSpec, got: EncoderSpec, what: str) -> str:
    return (f"this head was trained on {want.label()}, but the given encoder is {got.label()}: {what}. Load the "
            f"head with its own encoder (encoder_weights= this machine's copy of its {want.encoder_family.title} "
            f"weights), or train a head on this encoder (rdino embed --encoder {got.name}, then rdino train)")


def _accepts_flat_encoder_fields(cls: type) -> type:
    """0.2's flattened encoder fields (``encoder_name=``, ``image_size=``, ...) still build a config, folded into
    ``encoder`` with a ``DeprecationWarning``; passed with them, ``seed`` seeds the encoder too, as it did."""
    init: Callable[..., None] = cls.__init__  # type: ignore[misc]

    @functools.wraps(init)
    def __init__(self: Any, *args: Any, **kwargs: Any) -> None:
        flat = {k: kwargs.pop(k) for k in LEGACY_ENCODER_FIELDS if k in kwargs}
        if flat:
            if "encoder" in kwargs or args:
                raise TypeError(f"RewardModelConfig: pass encoder= or 0.2's flat encoder fields {sorted(flat)}, "
                                "not both")
            warn_deprecated(f"RewardModelConfig({', '.join(f'{k}=' for k in flat)})",
                            "RewardModelConfig(encoder=EncoderSpec(...))")
            spec = {LEGACY_ENCODER_FIELDS[k]: v for k, v in flat.items()}
            kwargs["encoder"] = EncoderSpec(**spec, **({"seed": kwargs["seed"]} if "seed" in kwargs else {}))
        init(self, *args, **kwargs)

    cls.__init__ = __init__  # type: ignore[misc]
    return cls


@_accepts_flat_encoder_fields
@dataclass
class RewardModelConfig:
    """Everything needed to rebuild a :class:`RewardModel` apart from the head weights.

    Attributes:
        encoder: the image encoder (:class:`~.encoders.EncoderSpec`: timm model name and so family, weights source,
            image size (the square side it sees, a multiple of the patch size), its own seed, timm build
            arguments; and once bound, fingerprint, weights format, surrogate recipe). Read shorthands:
            ``image_size``, ``encoder_name``, ``encoder_weights``, ``encoder_kwargs``, ``encoder_fingerprint``,
            ``surrogate``, ``surrogate_recipe``. 0.2's flat constructor arguments of those names still work
            (``DeprecationWarning``).
        num_views: camera views per sample.
        seed: seeds the head initialisation (the encoder has its own, ``encoder.seed``).
        text_encoder: sentence-transformers model name (or a local directory).
        text_encoder_fingerprint: the text encoder's weights hash, recorded when the head first embeds a goal
            (training) and checked whenever it meets a text encoder; ``None`` in heads written before it existed.
        render: how the pixels were made (cameras, resolution, quality flags, flips, jitter); see RenderSpec.
        head: the head's shape; ``num_tokens``/``token_dim`` are filled from the encoder when built.
        training: what the head was trained on, as later stages read it (tasks, prompts, second-view choices,
            score percentiles, recipe); see :class:`~rewarding_dino_gym.model.provenance.TrainingRecord`.
        metadata: free-form notes no code reads (dataset, history, compression).
        ensemble: set when the head is an ensemble of several heads over this encoder
            (:mod:`~rewarding_dino_gym.model.ensemble`); ``head`` is then its first member's shape. Left out of
            ``config.json`` when None, so a single head's config is as before.

    Raises:
        ValueError: ``num_views`` < 1, ``render.cameras`` does not name ``num_views`` cameras, or the render size
            is not the encoder's image size.
        TypeError: ``encoder=`` together with 0.2's flat encoder fields.

    Warns:
        DeprecationWarning: 0.2's flat encoder fields (``encoder_name=``, ``image_size=``, ...) were passed.

    Example:
        >>> from rewarding_dino_gym.model.encoders import EncoderSpec
        >>> from rewarding_dino_gym.rendering.renderer import RenderSpec
        >>> cfg = RewardModelConfig(EncoderSpec(image_size=512), render=RenderSpec(width=512, height=512))
        >>> back = RewardModelConfig.from_dict(cfg.to_dict())
        >>> back.render.cameras, back.encoder == cfg.encoder, back.encoder.family
        (('gripperPOV', 'corner'), True, 'dinov3')
    """

    encoder: EncoderSpec = field(default_factory=EncoderSpec)
    num_views: int = 2
    seed: int = 0
    text_encoder: str = DEFAULT_TEXT_ENCODER
    text_encoder_fingerprint: str | None = None
    render: RenderSpec = field(default_factory=RenderSpec)
    head: HeadConfig | None = None
    training: TrainingRecord = field(default_factory=TrainingRecord)
    metadata: dict[str, Any] = field(default_factory=dict)
    ensemble: EnsembleConfig | None = None

    def __post_init__(self) -> None:
        if isinstance(self.encoder, dict):
            self.encoder = EncoderSpec.from_dict(self.encoder)
        if isinstance(self.training, dict):
            self.training = TrainingRecord(**self.training)
        if isinstance(self.render, dict):
            self.render = RenderSpec(**self.render)
        if isinstance(self.head, dict):
            self.head = HeadConfig(**self.head)
        if isinstance(self.ensemble, dict):
            self.ensemble = EnsembleConfig(**self.ensemble)
        if self.num_views < 1:
            raise ValueError(f"num_views must be >= 1, got {self.num_views}")
        if len(self.render.cameras) != self.num_views:
            raise ValueError(f"render.cameras {list(self.render.cameras)} must name num_views={self.num_views} "
                             "cameras, one per view")
        if self.render.width != self.image_size or self.render.height != self.image_size:
            raise ValueError(f"render size {self.render.width}x{self.render.height} differs from image_size="
                             f"{self.image_size}; render at the size the encoder sees")

    @property
    def encoder_spec(self) -> EncoderSpec:
        """The image encoder this head is bound to (``encoder``; 0.2's name)."""
        return self.encoder

    # read shorthands of the encoder's fields (0.2's flat config fields): the spec stays the one source
    image_size = property(lambda self: self.encoder.image_size, doc="``encoder.image_size``")
    encoder_name = property(lambda self: self.encoder.name, doc="``encoder.name``")
    encoder_weights = property(lambda self: self.encoder.weights, doc="``encoder.weights``")
    encoder_kwargs = property(lambda self: self.encoder.model_kwargs, doc="``encoder.model_kwargs``")
    encoder_fingerprint = property(lambda self: self.encoder.fingerprint, doc="``encoder.fingerprint``")
    surrogate = property(lambda self: self.encoder.surrogate, doc="``encoder.surrogate``")
    surrogate_recipe = property(lambda self: self.encoder.surrogate_recipe, doc="``encoder.surrogate_recipe``")

    def to_dict(self) -> dict[str, Any]:
        """The config as ``config.json`` holds it (without ``format_version``, which ``save_pretrained`` adds).

        Returns:
            A JSON-able dict; ``ensemble`` only when set.
        """
        d = asdict(self)
        d["encoder"] = self.encoder.to_dict()
        d["render"] = self.render.to_dict()
        d["head"] = self.head.to_dict() if self.head else None
        d["training"] = self.training.to_dict()
        if self.ensemble is None:
            del d["ensemble"]
        else:
            d["ensemble"] = self.ensemble.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RewardModelConfig:
        """A config from a ``config.json`` dict of any format version this library reads.

        Args:
            d: the dict (older formats are converted: :func:`~.provenance.upgrade_config`).

        Returns:
            The config.

        Raises:
            ValueError: a format version newer than this library's, or a config that does not hold together.
        """
        return cls(**upgrade_config(d))
