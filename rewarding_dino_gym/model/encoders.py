"""Frozen encoders: a timm ViT of a registered family (default DINOv3 ViT-S/16) for patch tokens, all-MiniLM-L6-v2
for goal text.

The image encoder's family (:mod:`rewarding_dino_gym.model.families`: DINOv3, DINOv2) follows from its timm model
name and says how its weights are read. Weight sources (``weights=``):

* ``"hub"``: timm's pretrained download (``timm/<name>`` on the Hugging Face hub, e.g.
  ``timm/vit_small_patch16_dinov3.lvd1689m``, through ``huggingface_hub``'s cache: ``HF_HUB_OFFLINE=1`` uses a cached
  copy);
* ``"hf-hub:owner/name[@revision]"``: any hub repo holding the family's weights, e.g. a transformers release
  (the family's ``hub_ids``);
* ``"torch-hub"``: Meta's release file in torch.hub's cache, for families that have one (DINOv2);
* a local file or directory in one of the family's published formats: the family's module detects the format from
  the keys and converts it to timm's architecture, loading strictly (every key consumed or knowingly dropped);
* ``"random"``: a seeded random initialisation of the same architecture, the *surrogate* used where pretrained
  weights cannot be had. It warns, and everything derived from it carries ``surrogate=True`` and the family's
  recipe version. Its weights come from a portable integer RNG, not from torch's CPU-dependent init, so they are
  the same bytes on every machine (:mod:`rewarding_dino_gym.model.surrogate`).

Every encoder has a :attr:`ImageEncoder.fingerprint`: a hash of the exact weights, the model name, its build
arguments and the image size, stored with every feature cache and head derived from it, beside the whole
:class:`EncoderSpec` (family, weights format, numerics).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import warnings
from typing import Any

import numpy as np
import torch
from huggingface_hub import HfApi, constants, try_to_load_from_cache

from rewarding_dino_gym.common.defaults import DEFAULT_IMAGE_SIZE
from rewarding_dino_gym.common.warning_types import SurrogateEncoderWarning
from rewarding_dino_gym.model.encoder_common import check_images, resolve_device, weights_fingerprint  # noqa: F401
from rewarding_dino_gym.model.encoder_spec import (  # noqa: F401  (re-exported: this module's names before the split)
    DEFAULT_ENCODER,
    ENCODER_WEIGHTS_ENV_VAR,
    NUMERICS,
    SURROGATE_FORMAT,
    EncoderSpec,
    legacy_format,
)
from rewarding_dino_gym.model.families import (
    LoadReport,
    check_image_size,
    env_weights,
    family_of,
    load_weights,
)
from rewarding_dino_gym.model.precision import resolve_encoder_numerics
from rewarding_dino_gym.model.surrogate import build_surrogate
from rewarding_dino_gym.model.text_encoder import (  # noqa: F401  (re-exported, as above)
    DEFAULT_TEXT_ENCODER,
    OFFICIAL_MINILM_SHA256,
    TextEncoder,
    TextEncoderMismatchError,
    _file_sha256,
    _local_minilm_path,
)

log = logging.getLogger(__name__)


class ImageEncoder:
    """Frozen timm ViT returning patch tokens only (no CLS or register tokens).

    Input: uint8 ``(N, H, W, 3)`` with H and W multiples of the patch size; output: float32 tokens
    ``(N, h*w, D)`` and the grid ``(h, w)``. Always eval mode, never a gradient.

    Args:
        name: the timm model name; its family (:func:`~.families.family_of`) says how weights are read.
        weights: the weights source (the module doc lists them); ``random``: the seeded surrogate.
        image_size: the image side, a multiple of the patch size.
        seed: seeds the surrogate.
        device: where it runs (``None``/``"auto"``: CUDA when present).
        bf16: run the forward pass under bfloat16 autocast (``precision="bf16"``).
        model_kwargs: timm build arguments (``{"depth": 1}``: a one-block encoder).
        precision: what :meth:`encode` computes in (:attr:`precision`); a :mod:`.precision` name (``auto``
            resolved here, for this device and weights); None: ``bf16`` decides (``fp32`` unless set).

    Attributes:
        model: the timm model (eval mode, no gradients).
        family: its :class:`~.families.base.EncoderFamily`.
        surrogate: whether the weights are the seeded random init.
        load_report: how a local or hub-repo source was read (format, dropped keys); None for ``hub`` and
            ``random``.
        format: the weights' format (``surrogate``, ``timm``, or the load report's).
        patch_size: the patch side.
        embed_dim: the token width.
        calls: forward passes so far (callers that must never encode twice check it).
        numerics: the model's arithmetic (``fp32``), what a head binds to (:data:`NUMERICS`).

    Raises:
        ValueError: ``image_size`` is not a multiple of the patch size, or a precision that cannot run here
            (``int8`` off the CPU or without the ``fast`` extra; ``bf16=True`` with another ``precision``).
        UnknownEncoderError: no family owns ``name``.
        WeightsFormatError: the weights are in none of the family's formats, or do not fit the architecture.
        FileNotFoundError: a weights file or directory that does not exist.

    Warns:
        SurrogateEncoderWarning: ``weights="random"``: numbers made with it check the pipeline, not DINO features.

    Example:
        >>> import warnings
        >>> with warnings.catch_warnings():
        ...     warnings.simplefilter("ignore")  # the random-init surrogate warns
        ...     enc = ImageEncoder(weights="random", image_size=32, model_kwargs={"depth": 1})
        >>> tokens, grid = enc.encode(np.zeros((2, 32, 32, 3), np.uint8))
        >>> tokens.shape, grid, enc.format
        (torch.Size([2, 4, 384]), (2, 2), 'surrogate')
    """

    def __init__(
        self,
        name: str = DEFAULT_ENCODER,
        weights: str | os.PathLike = "random",
        image_size: int = DEFAULT_IMAGE_SIZE,
        seed: int = 0,
        device: str | torch.device | None = "cpu",
        bf16: bool = False,
        model_kwargs: dict[str, Any] | None = None,
        precision: str | None = None,
    ) -> None:
        import timm  # heavy (timm, torchvision); only when an image encoder is built

        if bf16 and precision not in (None, "bf16"):
            raise ValueError(f"bf16=True and precision={precision!r} ask for two precisions; pass one of them")
        self.name = name
        self.family = family_of(name)
        self.weights = str(weights)
        self.image_size = int(image_size)
        check_image_size(self.family, name, self.image_size)
        self.seed = int(seed)
        self.model_kwargs = dict(model_kwargs or {})
        self.device = resolve_device(device)
        self.numerics = NUMERICS[0]
        self.surrogate = self.weights == "random"
        self.surrogate_recipe = self.family.surrogate_recipe if self.surrogate else None
        self.load_report: LoadReport | None = None  # how a local/hub-repo source was read (format, dropped keys)
        self.model = self._build(timm)
        self.format = SURROGATE_FORMAT if self.surrogate else self.load_report.format if self.load_report else "timm"
        self.model.eval().requires_grad_(False).to(self.device)
        self.patch_size = int(self.model.patch_embed.patch_size[0])
        self.embed_dim = int(self.model.embed_dim)
        self.num_prefix_tokens = int(getattr(self.model, "num_prefix_tokens", 1))
        cfg = self.model.pretrained_cfg
        self._mean = torch.tensor(cfg.get("mean", (0.485, 0.456, 0.406)), device=self.device).view(1, 3, 1, 1)
        self._std = torch.tensor(cfg.get("std", (0.229, 0.224, 0.225)), device=self.device).view(1, 3, 1, 1)
        self._fingerprint: str | None = None
        self.calls = 0  # encoder forward passes, for callers that must prove they never encode twice
        self._fast: Any = None  # the int8 backend (fast_inference.FastPatchTokens), made on the first int8 encode
        self._precision = "fp32"
        self.precision = precision or ("bf16" if bf16 else "fp32")

    @property
    def precision(self) -> str:
        """What :meth:`encode` computes in: ``fp32`` (timm's float32 module: exact tokens), ``bf16`` (autocast) or
        ``int8`` (ONNX Runtime dynamic int8, :mod:`.fast_inference`: CPU only; the same float32 tokens within its
        error bound). Set it with any :mod:`.precision` name: ``auto`` resolves by
        :func:`~.precision.resolve_encoder_numerics` for this device and weights."""
        return self._precision

    @precision.setter
    def precision(self, value: str) -> None:
        self._precision = resolve_encoder_numerics(value, self.device, self.weights)

    @property
    def bf16(self) -> bool:
        """Whether :attr:`precision` is bf16; setting True makes it bf16, False turns bf16 into fp32."""
        return self._precision == "bf16"

    @bf16.setter
    def bf16(self, value: bool) -> None:
        if value:
            self.precision = "bf16"
        elif self._precision == "bf16":
            self.precision = "fp32"

    def precision_record(self) -> dict[str, Any]:
        """What a feature cache records about the precision its tokens were computed in (int8: its session for the
        encoder's image size is made first, so a broken export fails before anything is written).

        Returns:
            ``{"precision": ...}``, and for int8 ``"encoder_path"``: the backend's ``describe()`` (recipe version,
            opset, int8 recipe, library versions, the probe check's error).
        """
        if self._precision != "int8":
            return {"precision": self._precision}
        fast = self._int8()
        fast.prepare(self.image_size, self.image_size)
        return {"precision": "int8", "encoder_path": fast.describe()}

    def _int8(self) -> Any:
        from rewarding_dino_gym.model.fast_inference import thread_matched  # onnxruntime: only for int8

        self._fast = thread_matched(self._fast, self)
        return self._fast

    def __getstate__(self) -> dict[str, Any]:
        # an ONNX Runtime session neither pickles nor deep-copies (gymnasium's RecordConstructorArgs deep-copies a
        # wrapper's model): a copy remakes its int8 backend on first use, from the ONNX file cache
        return {**self.__dict__, "_fast": None}

    def _build(self, timm: Any) -> torch.nn.Module:
        kwargs: dict[str, Any] = {**self.family.build_kwargs(self.image_size), **self.model_kwargs}
        if self.surrogate:
            warnings.warn(
                f"Using a seeded random-init surrogate of {self.name} (seed={self.seed}, {self.family.title} recipe "
                f"v{self.surrogate_recipe}): NOT pretrained {self.family.title}. "
                "Numbers made with it check the pipeline, not the value of DINO features.",
                SurrogateEncoderWarning,
                stacklevel=3,
            )
            return build_surrogate(timm, self.name, self.seed, self.family, **kwargs)
        if self.weights == "hub":
            return timm.create_model(self.name, pretrained=True, **kwargs)
        model = timm.create_model(self.name, pretrained=False, **kwargs)
        self.load_report = load_weights(self.family, model, self.weights, self.name)
        log.info("encoder weights %s: %s format, dropped %s", self.weights, self.load_report.format,
                 self.load_report.dropped)
        return model

    @property
    def fingerprint(self) -> str:
        """Stable id of name (without its tag) + build arguments + image size + the exact weights (sha256, 16 hex
        digits; :func:`weights_fingerprint`), computed once."""
        if self._fingerprint is None:
            h = hashlib.sha256()
            h.update(json.dumps([self.name.split(".")[0], self.model_kwargs, self.image_size], sort_keys=True).encode())
            self._fingerprint = weights_fingerprint(self.model, h)
        return self._fingerprint

    def grid(self, height: int, width: int) -> tuple[int, int]:
        """The patch grid of an image size.

        Args:
            height: the image height in pixels.
            width: the image width in pixels.

        Returns:
            ``(height // patch_size, width // patch_size)``.
        """
        return height // self.patch_size, width // self.patch_size

    def preprocess(self, images: np.ndarray) -> torch.Tensor:
        """Images as the model's input: on the device, channels first, in [0, 1], normalised by the pretrained
        config's mean and std.

        Args:
            images: uint8 ``(N, H, W, 3)``, H and W multiples of the patch size.

        Returns:
            float32 ``(N, 3, H, W)``.

        Raises:
            TypeError: not a uint8 numpy array.
            ValueError: not ``(N, H, W, 3)``, or a side that is no multiple of the patch size.
        """
        images = check_images(images)
        _, h, w, _ = images.shape
        if h % self.patch_size or w % self.patch_size:
            raise ValueError(f"image sides must be multiples of the patch size {self.patch_size}, got {h}x{w}; "
                             f"resize to {self.image_size}x{self.image_size}")
        x = torch.from_numpy(np.ascontiguousarray(images)).to(self.device).permute(0, 3, 1, 2).float() / 255.0
        return (x - self._mean) / self._std

    @torch.inference_mode()
    def encode(self, images: np.ndarray) -> tuple[torch.Tensor, tuple[int, int]]:
        """The patch tokens of a batch of images (no class or register tokens); counts one call.

        Args:
            images: uint8 ``(N, H, W, 3)``, H and W multiples of the patch size.

        Returns:
            float32 tokens ``(N, h*w, D)`` on the device, and the grid ``(h, w)``; computed in :attr:`precision`
            (int8: through ONNX Runtime with torch's thread count, its session remade when that count changes).

        Raises:
            TypeError: not a uint8 numpy array.
            ValueError: not ``(N, H, W, 3)``, or a side that is no multiple of the patch size.
        """
        x = self.preprocess(images)
        self.calls += 1
        if self._precision == "int8":
            return self._int8().tokens(x), self.grid(*images.shape[1:3])
        with torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self._precision == "bf16"):
            feats = self.model.forward_features(x)
        tokens = feats[:, self.num_prefix_tokens :].float()
        return tokens, self.grid(*images.shape[1:3])

    @property
    def spec(self) -> EncoderSpec:
        """This encoder's identity (:class:`EncoderSpec`), fingerprint, family and format included."""
        return EncoderSpec(name=self.name, weights=self.weights, image_size=self.image_size, seed=self.seed,
                           model_kwargs=dict(self.model_kwargs), fingerprint=self.fingerprint,
                           surrogate=self.surrogate, surrogate_recipe=self.surrogate_recipe,
                           embed_dim=self.embed_dim, patch_size=self.patch_size, family=self.family.name,
                           format=self.format, numerics=self.numerics)

    def describe(self) -> dict[str, Any]:
        """What a derived artifact records about its encoder.

        Returns:
            ``spec.to_dict()``.
        """
        return self.spec.to_dict()


def _hub_reachable(repo: str) -> bool:
    """timm's weights file is in the Hugging Face cache, or (not offline) the hub answers within 5 s."""
    try:
        if isinstance(try_to_load_from_cache(repo, "model.safetensors"), str):
            return True
        if constants.HF_HUB_OFFLINE:
            return False

        HfApi().model_info(repo, timeout=5)
        return True
    except Exception:  # no network, no huggingface_hub, a gated repo without a token: not reachable
        return False


def choose_encoder_weights(explicit: str | None = None, name: str = DEFAULT_ENCODER) -> str:
    """The one rule every stage (``rdino embed``, ``rdino quickstart``, :class:`~.embed.EmbedConfig` left at
    None) uses to pick the image encoder ``name``'s weights, by its family (:mod:`.families`):

    1. the explicit argument / ``--encoder-weights`` flag (``hub``, ``hf-hub:owner/name``, ``torch-hub``, a file
       or directory, ``random``);
    2. the family's variable: ``$RDINO_DINOV3_WEIGHTS``, ``$RDINO_DINOV2_WEIGHTS``
       (``EncoderFamily.weights_env_var``);
    3. ``"hub"`` when timm's ``timm/<name>`` file is in the Hugging Face cache or the hub answers (never with
       ``HF_HUB_OFFLINE=1`` unless cached);
    4. ``"random"``: the seeded surrogate, which warns (:class:`SurrogateEncoderWarning`) when built.

    A head records the weights it was trained on (and their fingerprint); loading it elsewhere uses
    ``encoder_weights=`` (``RewardModel.from_pretrained``, ``gym.make(id, encoder_weights=...)``) to point at
    that machine's copy, and the fingerprint check decides whether they are the same weights.

    Args:
        explicit: the weights asked for (step 1); None or empty: the next steps decide.
        name: the encoder's timm model name (its family's variable and hub repo).

    Returns:
        The weights source.

    Raises:
        UnknownEncoderError: no family owns ``name``.

    Example:
        >>> choose_encoder_weights("random")
        'random'
    """
    if explicit:
        return str(explicit)
    family = family_of(name)
    return env_weights(family) or ("hub" if _hub_reachable(family.hub_ids(name)["timm"]) else "random")
