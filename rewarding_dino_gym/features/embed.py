"""``rdino embed``: run the frozen image encoder once over every stored image into a feature cache.

Cache layout (a directory, default ``<dataset>/features``)::

    cache.json              # the encoder's whole EncoderSpec (family, format, fingerprint), dataset, cameras,
                            # token shape, rows selection, format_version
    rows.npy                # dataset index rows in the cache (row i of every token file is dataset row rows[i])
    tokens_<camera>.npy     # float16 (R, T, D), memory-mappable (np.load(..., mmap_mode="r"))
    done.npy                # bool (num shards,): shards whose tokens are all written and flushed

Work proceeds shard by shard, batches never straddle shards, and ``done.npy`` is replaced atomically after
each shard's tokens are flushed; a killed run therefore resumes at the first unfinished shard and writes the
same bytes an uninterrupted run would.

``cache.json`` format versions: 1 (before encoder families) recorded a DINOv3 encoder without ``family``,
``format`` or ``numerics``; such a cache reads as that DINOv3 encoder in fp32 (:meth:`EncoderSpec.from_dict`) and
keeps its file as it was. 2 records them.

The precision the tokens were computed in is ``precision`` (``fp32``, ``bf16``, ``int8``: the encoder's,
:func:`~.precision.resolve_encoder_numerics`; :func:`~.precision.cache_precision` reads a cache from before it as
fp32, or by its ``bf16`` flag as bf16), and an int8 cache also records ``encoder_path``: the ONNX Runtime backend's
recipe version, opset, int8 recipe, library versions and probe check
(:meth:`~.encoders.ImageEncoder.precision_record`). A cache never mixes precisions, and a cache of one precision is
refused where another is asked for (:func:`~.precision.check_cache_precision`).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.common.ray_jobs import ray_actor_map
from rewarding_dino_gym.features.cache_files import (  # noqa: F401  (re-exported: embed was their home)
    CACHE_NAME,
    CacheWriter,
    cache_bytes,
    check_disk,
    open_tokens,
    save_atomic,
)
from rewarding_dino_gym.model.encoders import (
    DEFAULT_ENCODER,
    EncoderSpec,
    ImageEncoder,
    choose_encoder_weights,
)
from rewarding_dino_gym.model.precision import (
    Precision,
    cache_precision,
    check_precision,
    uses_bf16,
)

CACHE_FORMAT_VERSION = 2


@dataclass
class EmbedConfig:
    """What ``rdino embed`` encodes.

    Attributes:
        dataset: dataset directory.
        out: cache directory (default ``<dataset>/features``).
        encoder_name: the frozen image encoder's timm name; its family (DINOv3, DINOv2: :mod:`~.model.families`)
            follows from it, and the dataset's image size must be a multiple of its patch size.
        encoder_weights: hub | hf-hub:OWNER/NAME | torch-hub | random | a file or directory (any of the family's
            published formats); None: chosen when embedding by :func:`~.encoders.choose_encoder_weights` (the
            family's $RDINO_<FAMILY>_WEIGHTS, else hub when reachable, else the random-init surrogate).
        seed: seeds the surrogate encoder (recorded in the cache's encoder, apart from the head's seed).
        encoder_kwargs: timm build arguments as a JSON object, e.g. {"depth": 4} (a reduced-depth surrogate).
        cameras: cameras to embed (default: all the dataset has).
        kept_only: embed only frames kept by dedup (training sets); all frames for evaluation sets.
        batch_size: images per encoder pass.
        precision: the encoder's: ``auto`` (bf16 autocast where the device runs it natively; else, on a CPU, ONNX
            Runtime int8 for the surrogate encoder when the fast extra is installed; else fp32: :mod:`.precision`),
            ``bf16``, ``fp32`` (exact float32) or ``int8``; the cache records what ran (``precision``, and
            ``bf16`` as before).
        device: "auto" picks CUDA when present.
        ray: embed the shards on Ray actors, one encoder per actor (the cache's bytes are a local run's).
        ray_address: the Ray cluster to join; None: a local cluster.
        ray_workers: Ray actors to start.
        ray_threads: CPU threads of each Ray actor.

    Raises:
        ValueError: batch_size < 1, or an unknown precision.

    Example:
        >>> c = EmbedConfig("runs/data", encoder_weights="random", precision="fp32")
        >>> c.out.as_posix(), c.encoder_spec(64).family, c.bf16("cpu")
        ('runs/data/features', 'dinov3', False)
    """

    dataset: Path
    out: Path | None = None
    encoder_name: str = field(default=DEFAULT_ENCODER, metadata={"flags": ("--encoder",)})
    encoder_weights: str | None = field(default=None, metadata={"deprecated_flags": ("--weights",)})
    seed: int = 0
    encoder_kwargs: dict[str, Any] = field(default_factory=dict)
    cameras: tuple[str, ...] | None = None
    kept_only: bool = False
    batch_size: int = 16
    precision: Precision = "auto"
    device: str = "auto"
    ray: bool = False
    ray_address: str | None = None
    ray_workers: int = 2
    ray_threads: int = 1

    def __post_init__(self) -> None:
        self.dataset = Path(self.dataset)
        self.out = Path(self.out) if self.out else self.dataset / "features"
        if self.batch_size < 1:
            raise ValueError(f"batch_size must be >= 1, got {self.batch_size}")
        check_precision(self.precision)

    def bf16(self, device: Any) -> bool:
        """Whether this config runs the encoder in bf16 autocast on a device.

        Args:
            device: a ``torch.device`` or its name.

        Returns:
            True when ``precision`` resolves to bf16 there (:func:`~.precision.resolve_precision`).
        """
        return uses_bf16(self.precision, device)

    def encoder_spec(self, image_size: int) -> EncoderSpec:
        """The encoder this config names, not yet built.

        Args:
            image_size: the dataset's image side.

        Returns:
            Its :class:`~rewarding_dino_gym.model.encoder_spec.EncoderSpec` (``encoder_weights`` as a string:
            ``"None"`` when left None, so :func:`embed` fills it in first).
        """
        return EncoderSpec(name=self.encoder_name, weights=str(self.encoder_weights), image_size=image_size,
                           seed=self.seed, model_kwargs=dict(self.encoder_kwargs))


class FeatureCache:
    """Read side of a feature cache: memory-mapped float16 tokens per camera, rows into the dataset index.

    Attributes:
        root: the cache directory.
        meta: its ``cache.json``.
        rows: the dataset index row of each cache row.
        tokens: camera -> float16 ``(rows, tokens, dim)`` memory map.

    Args:
        root: the cache directory (``rdino embed``'s ``--out``).

    Raises:
        FileNotFoundError: ``root`` has no ``cache.json``.
        ValueError: the cache is incomplete (a killed ``rdino embed``: re-run it to finish).

    Example:
        >>> import tempfile, warnings
        >>> from rewarding_dino_gym.collect.collector import CollectConfig, collect
        >>> from rewarding_dino_gym.rendering.spec import RenderSpec
        >>> root = Path(tempfile.mkdtemp()) / "data"
        >>> _ = collect(CollectConfig(out=root, random_episodes=1, expert_episodes=0, max_steps=4,
        ...                           render=RenderSpec(width=32, height=32)), progress=False)
        >>> with warnings.catch_warnings():
        ...     warnings.simplefilter("ignore")  # the random-init surrogate encoder warns
        ...     _ = embed(EmbedConfig(root, encoder_weights="random", encoder_kwargs={"depth": 1}), progress=False)
        >>> cache = FeatureCache(root / "features")
        >>> cache.tokens["gripperPOV"].shape, cache.cameras, cache.encoder_spec.surrogate
        ((4, 4, 384), ['gripperPOV', 'corner'], True)
    """

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        if not (self.root / CACHE_NAME).is_file():
            raise FileNotFoundError(f"{self.root} is not a feature cache (no {CACHE_NAME}); make it with rdino embed")
        self.meta: dict[str, Any] = json.loads((self.root / CACHE_NAME).read_text())
        if not self.complete:
            raise ValueError(f"feature cache {self.root} is incomplete; re-run the same `rdino embed` to finish it")
        self.rows = np.load(self.root / "rows.npy")
        self.tokens = {c: np.load(self.root / f"tokens_{c}.npy", mmap_mode="r") for c in self.meta["cameras"]}
        self._cache_row = np.full(int(self.meta["dataset_frames"]), -1, np.int64)
        self._cache_row[self.rows] = np.arange(len(self.rows))

    @property
    def complete(self) -> bool:
        """Whether every shard's tokens are written (``done.npy`` all true)."""
        done = self.root / "done.npy"
        return done.is_file() and bool(np.load(done).all())

    @property
    def encoder_spec(self) -> EncoderSpec:
        """The encoder the cache was made with (a cache from before families: its DINOv3 encoder, fp32)."""
        return EncoderSpec.from_dict(self.meta["encoder"])

    @property
    def fingerprint(self) -> str:
        """The fingerprint of the encoder the cache was made with."""
        return str(self.encoder_spec.fingerprint)

    @property
    def cameras(self) -> list[str]:
        """The cameras the cache holds tokens of."""
        return list(self.meta["cameras"])

    @property
    def precision(self) -> str:
        """What the tokens were computed in (:func:`~rewarding_dino_gym.model.precision.cache_precision`): ``fp32``,
        ``bf16`` or ``int8``."""
        return cache_precision(self.meta)

    def cache_rows(self, dataset_rows: np.ndarray) -> np.ndarray:
        """The cache rows of dataset rows.

        Args:
            dataset_rows: rows of the dataset's index.

        Returns:
            The cache row of each (int64).

        Raises:
            ValueError: some rows were not embedded (a ``--kept-only`` cache).
        """
        out = self._cache_row[np.asarray(dataset_rows)]
        if (out < 0).any():
            raise ValueError(f"{int((out < 0).sum())} dataset rows are not in the cache (embedded with "
                             f"kept_only={self.meta['kept_only']}); re-embed without --kept-only")
        return out

    def check_camera(self, camera: str) -> None:
        """Check that the cache holds a camera's tokens.

        Args:
            camera: the camera name.

        Raises:
            ValueError: it does not (the message lists the cameras it has).
        """
        if camera not in self.tokens:
            raise ValueError(f"camera {camera!r} is not in the feature cache {self.root}; it has {self.cameras}")


def _path_recipe(meta: dict[str, Any]) -> Any:
    """What decides an int8 cache's tokens besides the encoder: the backend's path and recipe version."""
    path = meta.get("encoder_path") or {}
    return path.get("path"), path.get("recipe")


def _prepare(config: EmbedConfig, ds: Dataset, encoder: Any) -> tuple[dict[str, Any], np.ndarray, np.ndarray]:
    """Write or verify cache.json; return (meta, rows, done)."""
    out = config.out
    if ds.render.width != encoder.image_size or ds.render.height != encoder.image_size:
        raise ValueError(f"dataset images are {ds.render.width}x{ds.render.height} but the encoder is set to "
                         f"{encoder.image_size}; collect at the encoder's size (or pass that size)")
    cameras = list(config.cameras or ds.cameras)
    for c in cameras:
        if c not in ds.cameras:
            raise ValueError(f"camera {c!r} is not in the dataset {ds.root}; it has {list(ds.cameras)}")
    rows = np.flatnonzero(ds.index["kept"]) if config.kept_only else np.arange(ds.num_frames)
    grid = encoder.grid(encoder.image_size, encoder.image_size)
    meta = {"format_version": CACHE_FORMAT_VERSION, "encoder": encoder.describe(), "dataset": str(ds.root.resolve()),
            "dataset_frames": ds.num_frames,
            "cameras": cameras, "kept_only": bool(config.kept_only), "num_rows": int(len(rows)),
            "tokens": grid[0] * grid[1], "grid": list(grid), "dim": encoder.embed_dim, "dtype": "float16",
            "render": ds.render.to_dict(), "bf16": encoder.precision == "bf16", **encoder.precision_record()}
    out.mkdir(parents=True, exist_ok=True)
    path = out / CACHE_NAME
    if path.is_file():
        old = json.loads(path.read_text())
        recorded = EncoderSpec.from_dict(old["encoder"])  # a cache of format 1 as the encoder it was made with
        if recorded.tokens_key() != encoder.spec.tokens_key():
            raise ValueError(f"{out} holds features from another encoder ({recorded.label()}, not "
                             f"{encoder.spec.label()}); a cache never mixes encoders, image sizes or selections: "
                             "use a new --out")
        old = {**old, "precision": cache_precision(old), "path_recipe": _path_recipe(old)}
        new = {**meta, "path_recipe": _path_recipe(meta)}
        for key, what in (("cameras", "cameras"), ("kept_only", "row selection"), ("dataset_frames", "dataset"),
                          ("precision", "precision"), ("path_recipe", "int8 recipe")):
            if old.get(key) != new[key]:
                raise ValueError(f"{out} holds features from another {what} ({key}: {old.get(key)} vs {new[key]}); "
                                 "a cache never mixes encoders, image sizes, selections or precisions: use a new "
                                 "--out")
        rows_old = np.load(out / "rows.npy")
        if not np.array_equal(rows_old, rows):
            raise ValueError(f"{out} was made for other dataset rows; use a new --out")
    else:
        np.save(out / "rows.npy", rows)
        path.write_text(json.dumps(meta, indent=1) + "\n")
    done_path = out / "done.npy"
    done = np.load(done_path) if done_path.is_file() else np.zeros(len(ds.shards), bool)
    return meta, rows, done


def embed(config: EmbedConfig, encoder: Any | None = None, progress: bool = True) -> FeatureCache:
    """Embed every selected image of the dataset; resumes a killed run.

    With ``config.ray`` the shards are embedded on Ray actors (one encoder each, see :mod:`.ray_jobs`);
    the cache's bytes are the same as a local run's.

    Args:
        config: what to embed; ``encoder_weights`` None: the given encoder's weights, else
            :func:`~.encoders.choose_encoder_weights`.
        encoder: an image encoder already built (an :class:`~.encoders.ImageEncoder` or one with its interface:
            ``precision``, ``precision_record``), run in the config's precision for this run; None: built from the
            config at the dataset's image size.
        progress: a progress bar and the cache-size line.

    Returns:
        The finished cache.

    Raises:
        ValueError: the dataset's images are not the encoder's size, a camera is not in the dataset, or ``out``
            holds a cache of another encoder, cameras, row selection, dataset or precision.
        OSError: the disk under ``out`` cannot hold the cache.
    """

    if config.encoder_weights is None:
        config = replace(config, encoder_weights=encoder.weights if encoder else choose_encoder_weights(
            name=config.encoder_name))
    ds = Dataset(config.dataset)
    enc = encoder or build_encoder(config, ds)
    # the cache records the config's precision: a given encoder runs in it here (resolved for its device and weights)
    was = enc.precision
    enc.precision = config.precision
    try:
        meta, rows, done = _prepare(config, ds, enc)
        _embed_shards(config, ds, enc, meta, rows, done, progress)
    finally:
        enc.precision = was
    return FeatureCache(config.out)


def build_encoder(config: EmbedConfig, ds: Dataset) -> ImageEncoder:
    """The image encoder the config names, at the dataset's render size.

    Args:
        config: the run's config (encoder, weights, device, precision).
        ds: the dataset.

    Returns:
        The built encoder.
    """

    return config.encoder_spec(ds.render.width).build(config.device, precision=config.precision)


def open_cache_writer(config: EmbedConfig) -> CacheWriter:
    """A :class:`CacheWriter` with its own encoder built from the config (what each Ray actor holds).

    Args:
        config: the run's config.

    Returns:
        The writer.
    """
    ds = Dataset(config.dataset)
    return CacheWriter(config, build_encoder(config, ds), ds)


def _embed_shards(config: EmbedConfig, ds: Dataset, enc: Any, meta: dict[str, Any], rows: np.ndarray,
                  done: np.ndarray, progress: bool) -> None:
    shape = (len(rows), meta["tokens"], meta["dim"])
    check_disk(config.out, [config.out / f"tokens_{c}.npy" for c in meta["cameras"]], shape, progress)
    if progress:
        path = meta.get("encoder_path")
        print(f"encoder precision: {meta['precision']}" + (f" ({path['path']}, recipe r{path['recipe']}, "
              f"{path['threads']} thread(s))" if path else ""), flush=True)
    for c in meta["cameras"]:
        open_tokens(config.out / f"tokens_{c}.npy", shape)  # created here, before any worker opens them
    writer = CacheWriter(config, enc, ds)
    todo = [s for s in range(len(ds.shards)) if not done[s]]
    bar = tqdm(total=writer.images_in(todo), unit="img", desc="embed", disable=not progress)
    t0, n_img = time.perf_counter(), 0

    def advance(n: int) -> None:
        nonlocal n_img
        n_img += n
        bar.update(n)
        bar.set_postfix(img_per_s=f"{n_img / (time.perf_counter() - t0):.1f}")

    if config.ray:
        cfg = {**asdict(config), "ray": False}
        results = ray_actor_map(EmbedActor, (cfg, config.ray_threads), todo, config.ray_address, config.ray_workers,
                                config.ray_threads, method="embed_shard")
    else:
        results = ((s, writer.embed_shard(s, on_batch=advance)) for s in todo)
    for s, n in results:
        if config.ray:
            advance(n)
        done[s] = True
        save_atomic(config.out / "done.npy", done)
    bar.close()
    if not (config.out / "done.npy").is_file():  # a dataset with no shards
        save_atomic(config.out / "done.npy", done)


class EmbedActor:
    """A Ray actor (:func:`~.ray_jobs.ray_actor_map`) holding one encoder; embeds whole shards into the cache.

    Args:
        config_dict: the run's :class:`EmbedConfig` as a dict (``ray`` False).
        threads: torch CPU threads of this actor's process.

    Raises:
        RuntimeError: the encoder built from the config is not the one the cache was started with, or runs in
            another precision.
    """

    def __init__(self, config_dict: dict[str, Any], threads: int) -> None:
        torch.set_num_threads(threads)
        self.config = EmbedConfig(**config_dict)
        self.writer = open_cache_writer(self.config)
        want = self.writer.meta["encoder"]["fingerprint"]
        if self.writer.encoder.fingerprint != want:
            raise RuntimeError(f"the Ray worker's encoder has fingerprint {self.writer.encoder.fingerprint}, the cache "
                               f"was started with {want}: the worker builds its encoder from the EmbedConfig, so "
                               "pass the encoder's settings (weights, seed, encoder_kwargs) in the config")
        if self.writer.encoder.precision != cache_precision(self.writer.meta):
            raise RuntimeError(f"the Ray worker's encoder runs in {self.writer.encoder.precision}, the cache was "
                               f"started in {cache_precision(self.writer.meta)}: pass --precision explicitly, or "
                               "install the same optional extras (fast) on every worker")

    def embed_shard(self, shard: int) -> tuple[int, int]:
        """Embed one shard (:meth:`CacheWriter.embed_shard`).

        Args:
            shard: the shard number.

        Returns:
            ``(shard, images encoded)``.
        """
        return shard, self.writer.embed_shard(shard)
