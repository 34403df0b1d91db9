"""``RewardModel``: frozen image + text encoders and a FiLM reward head, built from a config.

Weights are kept apart from architecture (as timm does): ``save_pretrained(dir)`` writes ``config.json`` (the
full :class:`RewardModelConfig`, the encoder fingerprint and how the training pixels were rendered) and
``head.safetensors``; nothing is pickled. The encoders are frozen and rebuilt from the config on load, and a
head refuses to load onto an encoder whose fingerprint, image size or view count differs from its own.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from rewarding_dino_gym.common.defaults import DEFAULT_IMAGE_SIZE
from rewarding_dino_gym.hub.resolve import resolve_head
from rewarding_dino_gym.model.calibration import Calibrator
from rewarding_dino_gym.model.encoders import (
    DEFAULT_ENCODER,
    DEFAULT_TEXT_ENCODER,
    EncoderSpec,
    ImageEncoder,
    TextEncoder,
    TextEncoderMismatchError,
    check_images,
)
from rewarding_dino_gym.model.head import HeadConfig, RewardHead
from rewarding_dino_gym.model.provenance import CONFIG_FORMAT_VERSION, TrainingRecord, upgrade_config
from rewarding_dino_gym.model.surrogate import SURROGATE_RECIPE
from rewarding_dino_gym.rendering.spec import RenderSpec

log = logging.getLogger(__name__)

CONFIG_NAME = "config.json"
HEAD_NAME = "head.safetensors"
CALIBRATION_NAME = "calibration.json"
FORMAT_VERSION = CONFIG_FORMAT_VERSION  # config.json; see provenance.py for what changed


class EncoderMismatchError(ValueError):
    """A head was asked to run on an encoder other than the one it was trained on."""


def recorded_recipe(config: RewardModelConfig) -> int | None:
    """The surrogate recipe a config's head was trained on (1 for configs older than recipe versions)."""
    if not config.surrogate:
        return None
    return config.surrogate_recipe or 1


def check_surrogate_recipe(config: RewardModelConfig) -> None:
    """Refuse, before building anything, a surrogate head made with another surrogate recipe than this library's."""
    recipe = recorded_recipe(config)
    if recipe is not None and recipe != SURROGATE_RECIPE:
        raise EncoderMismatchError(_surrogate_mismatch(config, None))


def _surrogate_mismatch(config: RewardModelConfig, rebuilt: str | None) -> str:
    recipe = recorded_recipe(config)
    what = (f"surrogate recipe v{recipe}, this library builds recipe v{SURROGATE_RECIPE}"
            if recipe != SURROGATE_RECIPE else f"surrogate recipe v{recipe} (the same as this library's)")
    got = f" rebuilt to fingerprint {rebuilt}" if rebuilt else ""
    hint = ("recipe v1 (torch-seeded init) gave other weights on other CPUs and is withdrawn" if recipe == 1
            else "the surrogate was rebuilt differently (another seed, timm architecture or build arguments)")
    return (f"this head was trained on the seeded SURROGATE encoder ({config.encoder_name}, seed {config.seed}, "
            f"fingerprint {config.encoder_fingerprint}) made with {what}; the surrogate{got} is not the encoder the "
            f"head knows: {hint}. Use a head trained on recipe v{SURROGATE_RECIPE} (the shipped default is), or "
            "retrain this one on the current surrogate (rdino embed + rdino train)")


@dataclass
class RewardModelConfig:
    """Everything needed to rebuild a :class:`RewardModel` apart from the head weights.

    Attributes:
        encoder_name: timm model name (any ViT with patch tokens).
        encoder_weights: "hub", "random" (seeded surrogate) or a local weights file.
        image_size: square side the encoder sees; a multiple of the patch size.
        num_views: camera views per sample.
        seed: seeds the surrogate encoder and the head initialisation.
        encoder_kwargs: extra timm build arguments (tests use ``{"depth": 1}`` for a tiny encoder).
        text_encoder: sentence-transformers model name (or a local directory).
        text_encoder_fingerprint: the text encoder's weights hash, recorded when the head first embeds a goal
            (training) and checked whenever it meets a text encoder; ``None`` in heads written before it existed.
        render: how the pixels were made (cameras, resolution, quality flags, flips, jitter); see RenderSpec.
        head: the head's shape; ``num_tokens``/``token_dim`` are filled from the encoder when built.
        encoder_fingerprint: set when the head is bound to an encoder; checked on load.
        surrogate: True when the encoder is the random-init surrogate, not pretrained DINOv3.
        surrogate_recipe: version of the surrogate weight recipe the head was trained on (see
            :mod:`rewarding_dino_gym.model.surrogate`); ``None`` in configs written before versions existed, i.e.
            recipe 1.
        training: what the head was trained on, as later stages read it (tasks, prompts, second-view choices,
            score percentiles, recipe); see :class:`~rewarding_dino_gym.model.provenance.TrainingRecord`.
        metadata: free-form notes no code reads (dataset, history, compression).

    Example:
        >>> from rewarding_dino_gym.rendering.renderer import RenderSpec
        >>> cfg = RewardModelConfig(image_size=512, render=RenderSpec(width=512, height=512))
        >>> RewardModelConfig.from_dict(cfg.to_dict()).render.cameras
        ('gripperPOV', 'corner')
    """

    encoder_name: str = DEFAULT_ENCODER
    encoder_weights: str = "random"
    image_size: int = DEFAULT_IMAGE_SIZE
    num_views: int = 2
    seed: int = 0
    encoder_kwargs: dict[str, Any] = field(default_factory=dict)
    text_encoder: str = DEFAULT_TEXT_ENCODER
    text_encoder_fingerprint: str | None = None
    render: RenderSpec = field(default_factory=RenderSpec)
    head: HeadConfig | None = None
    encoder_fingerprint: str | None = None
    surrogate: bool | None = None
    surrogate_recipe: int | None = None
    training: TrainingRecord = field(default_factory=TrainingRecord)
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if isinstance(self.training, dict):
            self.training = TrainingRecord(**self.training)
        if isinstance(self.render, dict):
            self.render = RenderSpec(**self.render)
        if isinstance(self.head, dict):
            self.head = HeadConfig(**self.head)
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
        """The image encoder this head is bound to."""
        return EncoderSpec(self.encoder_name, self.encoder_weights, self.image_size, self.seed,
                           dict(self.encoder_kwargs), self.encoder_fingerprint, self.surrogate,
                           self.surrogate_recipe)

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["render"] = self.render.to_dict()
        d["head"] = self.head.to_dict() if self.head else None
        d["training"] = self.training.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> RewardModelConfig:
        """From a ``config.json`` dict of any format version this library reads (older ones are converted)."""
        return cls(**upgrade_config(d))


class RewardModel:
    """Language-conditioned image reward model (Rewarding DINO).

    Inference contract: ``score(views, prompt)`` takes a sequence of ``num_views`` uint8 arrays
    ``(N, H, W, 3)`` (one per camera, in ``config.render.cameras`` order, at ``image_size``) and returns
    float32 scores ``(N,)``; it runs in eval mode without gradients. Higher means closer to the goal; the
    scale is arbitrary (RankNet training fixes only the order and, through the temperature, the spread).

    Example:
        >>> import numpy as np
        >>> from rewarding_dino_gym import RewardModel, RewardModelConfig
        >>> from rewarding_dino_gym.rendering.renderer import RenderSpec
        >>> cfg = RewardModelConfig(image_size=32, encoder_kwargs={"depth": 1},
        ...                         render=RenderSpec(width=32, height=32))
        >>> model = RewardModel.from_config(cfg)  # doctest: +SKIP
        >>> views = [np.zeros((4, 32, 32, 3), np.uint8)] * 2
        >>> model.score(views, "open the drawer").shape  # doctest: +SKIP
        (4,)
    """

    def __init__(self, config: RewardModelConfig, image_encoder: ImageEncoder, head: RewardHead,
                 text_encoder: TextEncoder | None = None) -> None:
        self.config = config
        self.image_encoder = image_encoder
        self.head = head.to(image_encoder.device).eval()
        self._text_encoder = text_encoder
        self.calibrator: Any = None  # metrics.Calibrator, fitted by rdino evaluate
        self._check_binding()
        self._check_text_binding()

    # ----------------------------------------------------------------------------------------- building
    @staticmethod
    def build_image_encoder(config: RewardModelConfig, device: str | torch.device | None = "cpu",
                            bf16: bool = False, weights: str | None = None) -> ImageEncoder:
        # no fingerprint check here: the head's binding check (below) refuses a mismatch with its own message
        return config.encoder_spec.build(device, bf16, weights=weights, check=False)

    @classmethod
    def from_config(cls, config: RewardModelConfig, image_encoder: ImageEncoder | None = None,
                    text_encoder: TextEncoder | None = None, device: str | torch.device | None = "cpu",
                    bf16: bool = False) -> RewardModel:
        """A model with a freshly initialised (seeded) head bound to the config's encoder."""
        enc = image_encoder or cls.build_image_encoder(config, device, bf16)
        h, w = enc.grid(config.image_size, config.image_size)
        base = config.head or HeadConfig()
        head_cfg = HeadConfig(**{**base.to_dict(), "num_views": config.num_views, "num_tokens": h * w,
                                 "token_dim": enc.embed_dim})
        config.head = head_cfg
        config.encoder_fingerprint = enc.fingerprint
        config.surrogate = enc.surrogate
        config.surrogate_recipe = enc.surrogate_recipe
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            head = RewardHead(head_cfg)
        return cls(config, enc, head, text_encoder)

    def _check_binding(self) -> None:
        cfg, enc = self.config, self.image_encoder
        if cfg.head is None:
            raise ValueError("config.head is missing; build new models with RewardModel.from_config")
        if enc.image_size != cfg.image_size:
            raise EncoderMismatchError(f"head expects image_size={cfg.image_size}, encoder has {enc.image_size}")
        if cfg.head.num_views != cfg.num_views:
            raise EncoderMismatchError(f"head was built for {cfg.head.num_views} views, config says {cfg.num_views}")
        if cfg.encoder_fingerprint and enc.fingerprint != cfg.encoder_fingerprint:
            if cfg.surrogate and enc.surrogate:
                raise EncoderMismatchError(_surrogate_mismatch(cfg, enc.fingerprint))
            raise EncoderMismatchError(
                f"head was trained on encoder {cfg.encoder_fingerprint} ({cfg.encoder_name}, weights="
                f"{cfg.encoder_weights}) but the given encoder is {enc.fingerprint} (weights={enc.weights}); "
                "a head only works on the exact encoder it was trained on: retrain it on this encoder "
                "(rdino embed + rdino train) or load the matching encoder weights")

    @property
    def text_encoder(self) -> TextEncoder:
        """The goal-text encoder (built on first use), bound to the head like the image encoder."""
        if self._text_encoder is None:
            self._text_encoder = TextEncoder(self.config.text_encoder)
            self._check_text_binding()
        return self._text_encoder

    def _check_text_binding(self) -> None:
        cfg, te = self.config, self._text_encoder
        if te is None:
            return
        if cfg.text_encoder_fingerprint is None:  # an unbound head (being trained) binds to its text encoder
            cfg.text_encoder_fingerprint = te.fingerprint
        elif te.fingerprint != cfg.text_encoder_fingerprint:
            raise TextEncoderMismatchError(
                f"head was trained with text encoder {cfg.text_encoder_fingerprint} ({cfg.text_encoder}) but the "
                f"given one ({te.name}) is {te.fingerprint}: goal embeddings from other weights mean nothing to "
                "this head; load the text encoder it was trained with, or retrain the head")

    @property
    def device(self) -> torch.device:
        return self.image_encoder.device

    @property
    def surrogate(self) -> bool:
        return bool(self.image_encoder.surrogate)

    # ----------------------------------------------------------------------------------------- inference
    def check_views(self, views: Sequence[np.ndarray]) -> int:
        """Validate the per-view uint8 batches; return N."""
        if isinstance(views, np.ndarray):
            raise TypeError("views must be a sequence of per-camera arrays (N, H, W, 3), one per view, not one array")
        if len(views) != self.config.num_views:
            raise ValueError(f"expected {self.config.num_views} views ({list(self.config.render.cameras)}), "
                             f"got {len(views)}")
        size = self.config.image_size
        n = None
        for cam, v in zip(self.config.render.cameras, views):
            check_images(v, f"view {cam!r}")
            if v.shape[1:3] != (size, size):
                raise ValueError(f"view {cam!r} is {v.shape[1]}x{v.shape[2]}, the model expects {size}x{size}; "
                                 "render at the model's resolution (or use rdino score, which resizes)")
            if n is not None and v.shape[0] != n:
                raise ValueError(f"views have different batch sizes: {n} vs {v.shape[0]}")
            n = v.shape[0]
        return int(n)

    def encode_views(self, views: Sequence[np.ndarray]) -> torch.Tensor:
        """Tokens ``(N, V, T, D)`` from one encoder pass over all views stacked into one batch."""
        n = self.check_views(views)
        tokens, _ = self.image_encoder.encode(np.concatenate(list(views), axis=0))
        return tokens.view(len(views), n, *tokens.shape[1:]).transpose(0, 1)

    def goal_embedding(self, prompt: str) -> torch.Tensor:
        return torch.from_numpy(self.text_encoder.embed([prompt])[0]).to(self.device)

    def score_tokens(self, tokens: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Head scores ``(N,)`` from tokens ``(N, V, T, D)`` and goal ``(N, G)`` or ``(G,)``; keeps gradients."""
        return self.head(tokens.to(self.device), goal.to(self.device))

    @torch.inference_mode()
    def score_from_tokens(self, tokens: torch.Tensor, prompt: str) -> np.ndarray:
        """Inference on cached tokens: float32 ``(N,)``, eval mode, no gradient."""
        self.head.eval()
        return self.head(tokens.to(self.device), self.goal_embedding(prompt)).float().cpu().numpy()

    def score(self, views: Sequence[np.ndarray], prompt: str, batch_size: int = 64) -> np.ndarray:
        """Scores float32 ``(N,)`` for per-view uint8 ``(N, H, W, 3)`` arrays under ``prompt``."""
        n = self.check_views(views)
        out = [self.score_from_tokens(self.encode_views([v[i : i + batch_size] for v in views]), prompt)
               for i in range(0, n, batch_size)]
        return np.concatenate(out) if out else np.zeros(0, np.float32)

    def preference_probability(self, views_a: Sequence[np.ndarray], views_b: Sequence[np.ndarray], prompt: str,
                               method: str = "isotonic") -> np.ndarray:
        """Calibrated P(state a preferred over state b) ``(N,)`` for two batches of views of the same shape.

        The calibrator maps the score difference through isotonic regression (default) or temperature
        scaling, both fitted by ``rdino evaluate`` on held-out pairs and stored as ``calibration.json``.
        """
        if self.calibrator is None:
            raise ValueError("this model has no calibration; run `rdino evaluate MODEL DATASET --out REPORT` "
                             f"to fit one (it writes {CALIBRATION_NAME} into the model directory)")
        n_a, n_b = self.check_views(views_a), self.check_views(views_b)
        if n_a != n_b:
            raise ValueError(f"views_a has {n_a} states, views_b {n_b}; pass equally many")
        delta = self.score(views_a, prompt) - self.score(views_b, prompt)
        return self.calibrator.probability(delta, method).astype(np.float32)

    # ----------------------------------------------------------------------------------------- persistence
    def save_pretrained(self, directory: str | Path, dtype: torch.dtype = torch.float32) -> Path:
        """Write ``config.json`` + ``head.safetensors`` (``dtype`` float16 halves the file)."""
        directory = Path(directory)
        directory.mkdir(parents=True, exist_ok=True)
        state = {k: v.detach().to("cpu", dtype).contiguous() for k, v in self.head.state_dict().items()}
        tmp = directory / (HEAD_NAME + ".tmp")
        meta = {"format": "pt", "encoder_fingerprint": str(self.config.encoder_fingerprint)}
        save_file(state, str(tmp), metadata=meta)
        tmp.replace(directory / HEAD_NAME)
        d = {"format_version": FORMAT_VERSION, **self.config.to_dict()}
        (directory / CONFIG_NAME).write_text(json.dumps(d, indent=2) + "\n")
        if self.calibrator is not None:
            (directory / CALIBRATION_NAME).write_text(json.dumps(self.calibrator.to_dict()) + "\n")
        return directory

    @staticmethod
    def load_config(directory: str | Path) -> RewardModelConfig:
        path = Path(directory) / CONFIG_NAME
        if not path.is_file():
            raise FileNotFoundError(f"no {CONFIG_NAME} in {directory}: not a model directory written by "
                                    "RewardModel.save_pretrained (or rdino train)")
        return RewardModelConfig.from_dict(json.loads(path.read_text()))

    @classmethod
    def from_pretrained(cls, directory: str | Path, image_encoder: ImageEncoder | None = None,
                        text_encoder: TextEncoder | None = None, encoder_weights: str | None = None,
                        device: str | torch.device | None = "cpu", bf16: bool = False,
                        revision: str | None = None, token: str | None = None,
                        trust_remote_code: bool = False) -> RewardModel:
        """Load a head and rebuild its encoders; ``encoder_weights`` overrides the config's source.

        ``directory``: a local model directory, a shipped head's registry name, or a hub repo pushed by ``rdino
        weights push`` (``user/repo``, ``hf-hub:user/repo[@revision]``; ``revision``/``token`` as in
        ``huggingface_hub``), downloaded into the hub cache and checksum-verified (:mod:`.hub`). Loading runs no
        code from the head; the task specs its training record holds (``config.training.task_specs``) resolve
        their import paths only with ``trust_remote_code`` (:mod:`.trust`).
        """
        directory = resolve_head(directory, revision, token)
        config = cls.load_config(directory)
        rec = config.training
        origin = f"the head {str(directory)!r} (config.json, training.task_specs)"
        rec.task_specs = {k: v.with_origin(origin, trust_remote_code) for k, v in rec.task_specs.items()}
        if image_encoder is None and (encoder_weights or config.encoder_weights) == "random":
            check_surrogate_recipe(config)
        enc = image_encoder or cls.build_image_encoder(config, device, bf16, weights=encoder_weights)
        head = RewardHead(config.head)
        state = load_file(str(Path(directory) / HEAD_NAME))
        head.load_state_dict({k: v.float() for k, v in state.items()})
        model = cls(config, enc, head, text_encoder)
        cal_path = Path(directory) / CALIBRATION_NAME
        if cal_path.is_file():

            model.calibrator = Calibrator.from_dict(json.loads(cal_path.read_text()))
        return model
