"""``RewardModel``: frozen image + text encoders and a FiLM reward head, built from a config.

Weights are kept apart from architecture (as timm does): ``save_pretrained(dir)`` writes ``config.json`` (the
full :class:`RewardModelConfig`, the encoder fingerprint and how the training pixels were rendered) and
``head.safetensors``; nothing is pickled. The encoders are frozen and rebuilt from the config on load, and a
head refuses to load onto an encoder of another family, numerics, fingerprint, image size or view count than its
own, naming both encoders (family, weights format, fingerprint) and the fix.

The image encoder travels whole: ``config.encoder`` is the :class:`~.encoders.EncoderSpec` (its own ``seed``), one
key of ``config.json`` (format 3). Configs of formats 1-2 (flat ``encoder_name``, ``image_size``, ...; one
``seed`` for the surrogate and the head) are read as the DINOv3 encoders they were (:mod:`.provenance`).
"""

from __future__ import annotations

import json
import logging
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
from safetensors.torch import load_file, save_file

from rewarding_dino_gym.hub.resolve import resolve_head
from rewarding_dino_gym.model.calibration import Calibrator
from rewarding_dino_gym.model.encoders import (
    ImageEncoder,
    TextEncoder,
    TextEncoderMismatchError,
    check_images,
)
from rewarding_dino_gym.model.ensemble import build_head
from rewarding_dino_gym.model.head import HeadConfig, RewardHead
from rewarding_dino_gym.model.model_config import (  # re-exported: this module was their home until 0.3
    EncoderMismatchError,
    RewardModelConfig,
    check_surrogate_recipe,
    encoder_mismatch_message,
    recorded_recipe,
    surrogate_mismatch_message,
)
from rewarding_dino_gym.model.provenance import (
    CONFIG_FORMAT_VERSION,
)

__all__ = ["CALIBRATION_NAME", "CONFIG_NAME", "FORMAT_VERSION", "HEAD_NAME", "EncoderMismatchError", "RewardModel",
           "RewardModelConfig", "check_surrogate_recipe", "recorded_recipe"]

log = logging.getLogger(__name__)

CONFIG_NAME = "config.json"
HEAD_NAME = "head.safetensors"
CALIBRATION_NAME = "calibration.json"
FORMAT_VERSION = CONFIG_FORMAT_VERSION  # config.json; see provenance.py for what changed


class RewardModel:
    """Language-conditioned image reward model (Rewarding DINO).

    Inference contract: ``score(views, prompt)`` takes a sequence of ``num_views`` uint8 arrays
    ``(N, H, W, 3)`` (one per camera, in ``config.render.cameras`` order, at ``image_size``) and returns
    float32 scores ``(N,)``; it runs in eval mode without gradients. Higher means closer to the goal; the
    scale is arbitrary (RankNet training fixes only the order and, through the temperature, the spread).

    Build one with :meth:`from_config` (a fresh head) or :meth:`from_pretrained` (a trained one); the constructor
    binds a head to encoders already built.

    Args:
        config: the model's config (``config.head`` set).
        image_encoder: the image encoder the head was trained on (same family, numerics, image size and, when the
            config records one, fingerprint).
        head: the head module (moved to the encoder's device, eval mode).
        text_encoder: the goal-text encoder; None: built from ``config.text_encoder`` on first use.

    Attributes:
        config: the model's config.
        image_encoder: the frozen image encoder.
        head: the reward head.
        calibrator: the preference calibration ``rdino evaluate`` fitted (``calibration.json``); None: none.

    Raises:
        ValueError: ``config.head`` is missing.
        EncoderMismatchError: the image encoder is not the head's (family, numerics, image size, view count,
            fingerprint); the message names both encoders and the fix.
        TextEncoderMismatchError: the text encoder's fingerprint is not the one the head recorded.

    Example:
        >>> import warnings
        >>> import numpy as np
        >>> from rewarding_dino_gym import RewardModel, RewardModelConfig
        >>> from rewarding_dino_gym.model.encoders import EncoderSpec
        >>> from rewarding_dino_gym.rendering.renderer import RenderSpec
        >>> cfg = RewardModelConfig(EncoderSpec(image_size=32, model_kwargs={"depth": 1}),
        ...                         render=RenderSpec(width=32, height=32))
        >>> with warnings.catch_warnings():
        ...     warnings.simplefilter("ignore")  # the random-init surrogate warns
        ...     model = RewardModel.from_config(cfg)
        >>> views = [np.zeros((4, 32, 32, 3), np.uint8)] * 2
        >>> model.score(views, "open the drawer").shape
        (4,)
    """

    def __init__(self, config: RewardModelConfig, image_encoder: ImageEncoder, head: torch.nn.Module,
                 text_encoder: TextEncoder | None = None) -> None:
        self.config = config
        self.image_encoder = image_encoder
        self.head = head.to(image_encoder.device).eval()
        self._text_encoder = text_encoder
        self.calibrator: Calibrator | None = None  # fitted by rdino evaluate
        self._check_binding()
        self._check_text_binding()

    # ----------------------------------------------------------------------------------------- building
    @staticmethod
    def build_image_encoder(config: RewardModelConfig, device: str | torch.device | None = "cpu",
                            bf16: bool = False, weights: str | None = None) -> ImageEncoder:
        """Build the image encoder a config records (no fingerprint check here: binding the head refuses a
        mismatch with its own message).

        Args:
            config: the head's config (``config.encoder``).
            device: where it runs (``None``/``"auto"``: CUDA when present).
            bf16: run it under bfloat16 autocast.
            weights: overrides the recorded weights source (this machine's copy).

        Returns:
            The encoder.

        Warns:
            SurrogateEncoderWarning: the weights are ``random``.
        """
        return config.encoder.build(device, bf16, weights=weights, check=False)

    @classmethod
    def from_config(cls, config: RewardModelConfig, image_encoder: ImageEncoder | None = None,
                    text_encoder: TextEncoder | None = None, device: str | torch.device | None = "cpu",
                    bf16: bool = False) -> RewardModel:
        """A model with a freshly initialised head (seeded by ``config.seed``) bound to the config's encoder.

        The config is completed in place: ``config.head`` gets the encoder's token count and width, and
        ``config.encoder`` what was built (fingerprint, surrogate, format, ...).

        Args:
            config: the model's config.
            image_encoder: the encoder, already built (it must be the config's); None: built from the config.
            text_encoder: the goal-text encoder; None: built on first use.
            device: where a built encoder runs.
            bf16: run a built encoder under bfloat16 autocast.

        Returns:
            The model.

        Warns:
            SurrogateEncoderWarning: a built encoder's weights are ``random``.
        """
        enc = image_encoder or cls.build_image_encoder(config, device, bf16)
        h, w = enc.grid(config.image_size, config.image_size)
        base = config.head or HeadConfig()
        head_cfg = HeadConfig(**{**base.to_dict(), "num_views": config.num_views, "num_tokens": h * w,
                                 "token_dim": enc.embed_dim})
        config.head = head_cfg
        built = enc.spec  # what was built; what to build (name, weights, size, seed, kwargs) stays the config's
        config.encoder = replace(config.encoder, fingerprint=built.fingerprint, surrogate=built.surrogate,
                                 surrogate_recipe=built.surrogate_recipe, embed_dim=built.embed_dim,
                                 patch_size=built.patch_size, format=built.format, numerics=built.numerics)
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(config.seed)
            head = RewardHead(head_cfg)
        return cls(config, enc, head, text_encoder)

    def _check_binding(self) -> None:
        cfg, enc = self.config, self.image_encoder
        want, got = cfg.encoder, enc.spec
        if cfg.head is None:
            raise ValueError("config.head is missing; build new models with RewardModel.from_config")
        if got.family != want.family:
            why = "a head reads only the tokens of the encoder family it was trained on"
            raise EncoderMismatchError(encoder_mismatch_message(want, got, why))
        # numerics is the model's arithmetic (fp32), not the precision a run computes its tokens in: a head trained
        # on fp32 tokens binds to an encoder running bf16 autocast or int8 (ImageEncoder.precision), as those
        # approximate the same tokens; the precision is recorded where tokens are kept (feature caches, reports)
        if got.numerics != want.numerics:
            why = f"its tokens were computed in {want.numerics}, not {got.numerics}"
            raise EncoderMismatchError(encoder_mismatch_message(want, got, why))
        if enc.image_size != cfg.image_size:
            raise EncoderMismatchError(f"head expects image_size={cfg.image_size}, encoder has {enc.image_size}")
        if cfg.head.num_views != cfg.num_views:
            raise EncoderMismatchError(f"head was built for {cfg.head.num_views} views, config says {cfg.num_views}")
        if want.fingerprint and got.fingerprint != want.fingerprint:
            if want.surrogate and enc.surrogate:
                raise EncoderMismatchError(surrogate_mismatch_message(cfg, got.fingerprint))
            # the same weights in another format have the same fingerprint and pass: other weights are refused
            why = "a head only works on the exact weights it was trained on (same fingerprint)"
            raise EncoderMismatchError(encoder_mismatch_message(want, got, why))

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
        """Where the encoder and the head run."""
        return self.image_encoder.device

    @property
    def surrogate(self) -> bool:
        """Whether the image encoder is the seeded random-init surrogate."""
        return bool(self.image_encoder.surrogate)

    # ----------------------------------------------------------------------------------------- inference
    def check_views(self, views: Sequence[np.ndarray]) -> int:
        """Validate the per-view batches.

        Args:
            views: one uint8 ``(N, H, W, 3)`` array per camera, in ``config.render.cameras`` order, at the
                model's image size.

        Returns:
            N, the batch size.

        Raises:
            TypeError: one array instead of a sequence of them, or a view that is not a uint8 numpy array.
            ValueError: another number of views than ``num_views``, a view at another size or of another batch
                size than the first.
        """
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
        """The views' patch tokens, from one encoder pass over all views stacked into one batch.

        Args:
            views: one uint8 ``(N, H, W, 3)`` array per camera (:meth:`check_views`).

        Returns:
            float32 tokens ``(N, V, T, D)`` on the model's device.
        """
        n = self.check_views(views)
        tokens, _ = self.image_encoder.encode(np.concatenate(list(views), axis=0))
        return tokens.view(len(views), n, *tokens.shape[1:]).transpose(0, 1)

    def goal_embedding(self, prompt: str) -> torch.Tensor:
        """A prompt's goal embedding.

        Args:
            prompt: the goal text.

        Returns:
            float32 ``(G,)`` on the model's device (L2-normalised, from :attr:`text_encoder`).
        """
        return torch.from_numpy(self.text_encoder.embed([prompt])[0]).to(self.device)

    def score_tokens(self, tokens: torch.Tensor, goal: torch.Tensor) -> torch.Tensor:
        """Head scores of tokens under goal embeddings, in the head's current mode and keeping gradients (for
        training and probes; :meth:`score_from_tokens` is inference).

        Args:
            tokens: ``(N, V, T, D)``.
            goal: ``(N, G)``, or ``(G,)`` for all rows.

        Returns:
            Scores ``(N,)``.
        """
        return self.head(tokens.to(self.device), goal.to(self.device))

    @torch.inference_mode()
    def score_from_tokens(self, tokens: torch.Tensor, prompt: str) -> np.ndarray:
        """Inference on tokens already encoded (a feature cache's): eval mode, no gradient.

        Args:
            tokens: ``(N, V, T, D)``.
            prompt: the goal text.

        Returns:
            float32 scores ``(N,)``.
        """
        self.head.eval()
        return self.head(tokens.to(self.device), self.goal_embedding(prompt)).float().cpu().numpy()

    def score(self, views: Sequence[np.ndarray], prompt: str, batch_size: int = 64) -> np.ndarray:
        """Score states: higher is closer to the goal.

        Args:
            views: one uint8 ``(N, H, W, 3)`` array per camera, in ``config.render.cameras`` order, at the
                model's image size.
            prompt: the goal text.
            batch_size: states per encoder pass.

        Returns:
            float32 scores ``(N,)``.

        Raises:
            TypeError: a view that is not a uint8 numpy array, or one array instead of one per camera.
            ValueError: another number of views, another size or unequal batch sizes (:meth:`check_views`).
        """
        n = self.check_views(views)
        out = [self.score_from_tokens(self.encode_views([v[i : i + batch_size] for v in views]), prompt)
               for i in range(0, n, batch_size)]
        return np.concatenate(out) if out else np.zeros(0, np.float32)

    def preference_probability(self, views_a: Sequence[np.ndarray], views_b: Sequence[np.ndarray], prompt: str,
                               method: str = "isotonic") -> np.ndarray:
        """Calibrated P(state a preferred over state b) ``(N,)`` for two batches of views of the same shape.

        The calibrator maps the score difference through isotonic regression (default) or temperature
        scaling, both fitted by ``rdino evaluate`` on held-out pairs and stored as ``calibration.json``.

        Args:
            views_a: the first states' views (one array per camera).
            views_b: the second states' views, as many states.
            prompt: the goal text.
            method: ``isotonic`` or ``temperature``.

        Returns:
            float32 probabilities ``(N,)``.

        Raises:
            ValueError: the model has no calibration (run ``rdino evaluate``), or the batches hold other numbers of
                states.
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
        """Write the model directory: ``config.json``, ``head.safetensors`` and, when fitted, ``calibration.json``.

        The head file is written under a temporary name and renamed, so a killed write leaves no broken head.

        Args:
            directory: the model directory (created).
            dtype: the head weights' dtype on disk (``torch.float16`` halves the file; loading reads float32).

        Returns:
            The directory.

        Example:
            >>> import tempfile, warnings
            >>> from rewarding_dino_gym.model.encoders import EncoderSpec
            >>> from rewarding_dino_gym.rendering.spec import RenderSpec
            >>> cfg = RewardModelConfig(EncoderSpec(image_size=32, model_kwargs={"depth": 1}),
            ...                         render=RenderSpec(width=32, height=32))
            >>> with warnings.catch_warnings():
            ...     warnings.simplefilter("ignore")  # the random-init surrogate warns
            ...     model = RewardModel.from_config(cfg)
            ...     out = model.save_pretrained(tempfile.mkdtemp())
            ...     back = RewardModel.from_pretrained(out, text_encoder=model.text_encoder)
            >>> sorted(p.name for p in out.iterdir()), back.config.encoder == model.config.encoder
            (['config.json', 'head.safetensors'], True)
        """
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
        """A model directory's config, without building anything.

        Args:
            directory: a local model directory.

        Returns:
            Its ``config.json``, in the current format.

        Raises:
            FileNotFoundError: the directory has no ``config.json``.
        """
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

        Args:
            directory: a model directory, a shipped head's name, or a hub repo (above).
            image_encoder: the head's encoder, already built; None: rebuilt from the config.
            text_encoder: the goal-text encoder; None: built on first use.
            encoder_weights: this machine's copy of the encoder's weights (overrides the recorded source; the
                fingerprint check decides whether they are the same weights).
            device: where a rebuilt encoder and the head run.
            bf16: run a rebuilt encoder under bfloat16 autocast.
            revision: the hub revision (branch, tag, commit) of a repo source.
            token: the Hugging Face token of a private repo source.
            trust_remote_code: let the recorded task specs resolve code outside this package.

        Returns:
            The model, its calibration loaded when the directory has one.

        Raises:
            FileNotFoundError: the directory has no ``config.json``, or a hub source cannot be fetched.
            EncoderMismatchError: the encoder is not the head's (another family, numerics, image size, fingerprint,
                or a surrogate of another recipe).
            TextEncoderMismatchError: the text encoder is not the head's.

        Warns:
            SurrogateEncoderWarning: the rebuilt encoder's weights are ``random``.

        Example:
            >>> import warnings
            >>> with warnings.catch_warnings():
            ...     warnings.simplefilter("ignore")  # the shipped heads run on the surrogate encoder
            ...     model = RewardModel.from_pretrained("rdino-surrogate-v2-s16d4-64m02-24task")
            >>> model.config.render.cameras, model.config.image_size, model.surrogate
            (('gripperPOV', 'corner'), 64, True)
        """
        directory = resolve_head(directory, revision, token)
        config = cls.load_config(directory)
        rec = config.training
        origin = f"the head {str(directory)!r} (config.json, training.task_specs)"
        rec.task_specs = {k: v.with_origin(origin, trust_remote_code) for k, v in rec.task_specs.items()}
        if image_encoder is None and (encoder_weights or config.encoder.weights) == "random":
            check_surrogate_recipe(config)
        enc = image_encoder or cls.build_image_encoder(config, device, bf16, weights=encoder_weights)
        head = build_head(config.head, config.ensemble)
        state = load_file(str(Path(directory) / HEAD_NAME))
        head.load_state_dict({k: v.float() for k, v in state.items()})
        model = cls(config, enc, head, text_encoder)
        cal_path = Path(directory) / CALIBRATION_NAME
        if cal_path.is_file():

            model.calibrator = Calibrator.from_dict(json.loads(cal_path.read_text()))
        return model
