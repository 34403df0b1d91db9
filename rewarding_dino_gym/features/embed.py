"""``rdino embed``: run the frozen image encoder once over every stored image into a feature cache.

Cache layout (a directory, default ``<dataset>/features``)::

    cache.json              # encoder description + fingerprint, dataset, cameras, token shape, rows selection
    rows.npy                # dataset index rows in the cache (row i of every token file is dataset row rows[i])
    tokens_<camera>.npy     # float16 (R, T, D), memory-mappable (np.load(..., mmap_mode="r"))
    done.npy                # bool (num shards,): shards whose tokens are all written and flushed

Work proceeds shard by shard, batches never straddle shards, and ``done.npy`` is replaced atomically after
each shard's tokens are flushed; a killed run therefore resumes at the first unfinished shard and writes the
same bytes an uninterrupted run would.
"""

from __future__ import annotations

import json
import shutil
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.common.ray_jobs import ray_actor_map
from rewarding_dino_gym.model.encoders import DEFAULT_ENCODER, EncoderSpec, choose_encoder_weights, resolve_device
from rewarding_dino_gym.model.precision import Precision, check_precision, resolve_precision, uses_bf16

CACHE_NAME = "cache.json"


@dataclass
class EmbedConfig:
    """What ``rdino embed`` encodes.

    Attributes:
        dataset: dataset directory.
        out: cache directory (default ``<dataset>/features``).
        encoder_name: the frozen image encoder's timm name.
        encoder_weights: hub | hf-hub:OWNER/NAME | random | a file or directory (any DINOv3 format); None: chosen
            when embedding by :func:`~.encoders.choose_encoder_weights` ($RDINO_DINOV3_WEIGHTS, else hub when
            reachable, else the random-init surrogate).
        seed: seeds the surrogate encoder.
        encoder_kwargs: timm build arguments as a JSON object, e.g. {"depth": 4} (a reduced-depth surrogate).
        cameras: cameras to embed (default: all the dataset has).
        kept_only: embed only frames kept by dedup (training sets); all frames for evaluation sets.
        batch_size: images per encoder pass.
        precision: ``auto`` (bf16 autocast where the device runs it natively, else fp32; :mod:`.precision`),
            ``bf16`` or ``fp32``; the cache records what ran (``precision``, and ``bf16`` as before).
        device: "auto" picks CUDA when present.
        ray / ray_address / ray_workers / ray_threads: embed shards on Ray actors (``ray_address`` None: a local
            cluster), ``ray_workers`` actors of ``ray_threads`` CPU threads each, one encoder per actor.
    """

    dataset: Path
    out: Path | None = None
    encoder_name: str = field(default=DEFAULT_ENCODER, metadata={"flags": ("--encoder",)})
    encoder_weights: str | None = field(default=None, metadata={"flags": ("--weights",)})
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
        """Whether this config runs the encoder in bf16 autocast on ``device``."""
        return uses_bf16(self.precision, device)


class FeatureCache:
    """Read side of a feature cache: memory-mapped float16 tokens per camera, rows into the dataset index.

    Example:
        >>> cache = FeatureCache("data/train/features")  # doctest: +SKIP
        >>> cache.tokens["gripperPOV"].shape  # doctest: +SKIP
        (1234, 196, 384)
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
        done = self.root / "done.npy"
        return done.is_file() and bool(np.load(done).all())

    @property
    def encoder_spec(self) -> EncoderSpec:
        """The encoder the cache was made with."""
        return EncoderSpec.from_dict(self.meta["encoder"])

    @property
    def fingerprint(self) -> str:
        return str(self.encoder_spec.fingerprint)

    @property
    def cameras(self) -> list[str]:
        return list(self.meta["cameras"])

    def cache_rows(self, dataset_rows: np.ndarray) -> np.ndarray:
        """Cache rows for dataset rows; a clear error for rows that were not embedded."""
        out = self._cache_row[np.asarray(dataset_rows)]
        if (out < 0).any():
            raise ValueError(f"{int((out < 0).sum())} dataset rows are not in the cache (embedded with "
                             f"kept_only={self.meta['kept_only']}); re-embed without --kept-only")
        return out

    def check_camera(self, camera: str) -> None:
        if camera not in self.tokens:
            raise ValueError(f"camera {camera!r} is not in the feature cache {self.root}; it has {self.cameras}")


def _open_tokens(path: Path, shape: tuple[int, ...]) -> np.memmap:
    if path.is_file():
        arr = np.load(path, mmap_mode="r+")
        if arr.shape != shape:
            raise ValueError(f"{path} has shape {arr.shape}, expected {shape}; delete the cache to rebuild it")
        return arr
    return np.lib.format.open_memmap(path, mode="w+", dtype=np.float16, shape=shape)


def _save_atomic(path: Path, arr: np.ndarray) -> None:
    tmp = path.with_suffix(".tmp.npy")
    np.save(tmp, arr)
    tmp.replace(path)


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
    meta = {"encoder": encoder.describe(), "dataset": str(ds.root.resolve()), "dataset_frames": ds.num_frames,
            "cameras": cameras, "kept_only": bool(config.kept_only), "num_rows": int(len(rows)),
            "tokens": grid[0] * grid[1], "grid": list(grid), "dim": encoder.embed_dim, "dtype": "float16",
            "render": ds.render.to_dict(), "bf16": config.bf16(encoder.device),
            "precision": resolve_precision(config.precision, encoder.device)}
    out.mkdir(parents=True, exist_ok=True)
    path = out / CACHE_NAME
    if path.is_file():
        old = json.loads(path.read_text())
        for key, what in (("encoder", "encoder"), ("cameras", "cameras"), ("kept_only", "row selection"),
                          ("dataset_frames", "dataset"), ("bf16", "precision")):
            if old.get(key) != meta[key]:
                raise ValueError(f"{out} holds features from another {what} ({key}: {old.get(key)} vs {meta[key]}); "
                                 "a cache never mixes encoders, image sizes or selections: use a new --out")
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
    """Embed every selected image of the dataset; resumes a killed run; returns the cache.

    With ``config.ray`` the shards are embedded on Ray actors (one encoder each, see :mod:`.ray_jobs`);
    the cache's bytes are the same as a local run's.
    """

    if config.encoder_weights is None:
        config = replace(config, encoder_weights=encoder.weights if encoder else choose_encoder_weights(
            name=config.encoder_name))
    ds = Dataset(config.dataset)
    enc = encoder or build_encoder(config, ds)
    meta, rows, done = _prepare(config, ds, enc)
    # the cache records the config's precision: a given encoder runs in it here
    was_bf16, enc.bf16 = enc.bf16, config.bf16(enc.device)
    try:
        _embed_shards(config, ds, enc, meta, rows, done, progress)
    finally:
        enc.bf16 = was_bf16
    return FeatureCache(config.out)


class CacheWriter:
    """Writes one shard's token rows (every camera) into a prepared cache's memory-mapped files.

    The unit of embedding: a shard's rows depend only on its images and the encoder, so local runs and Ray
    actors (:mod:`.ray_jobs`) use this same writer, and any process may write any shard.
    """

    def __init__(self, config: EmbedConfig, encoder: Any, ds: Dataset | None = None) -> None:
        self.config, self.encoder = config, encoder
        self.ds = ds or Dataset(config.dataset)
        self.meta = meta = json.loads((config.out / CACHE_NAME).read_text())
        self.rows = np.load(config.out / "rows.npy")
        shape = (len(self.rows), meta["tokens"], meta["dim"])
        self.tokens = {c: _open_tokens(config.out / f"tokens_{c}.npy", shape) for c in meta["cameras"]}
        self.shard_of = self.ds.index["shard"][self.rows]

    def images_in(self, shards: list[int]) -> int:
        return int(np.isin(self.shard_of, shards).sum()) * len(self.tokens)

    def embed_shard(self, shard: int, on_batch: Any = None) -> int:
        """Encode and write every cached row of ``shard``; returns the number of images."""
        cache_rows = np.flatnonzero(self.shard_of == shard)
        frames = self.ds.index["frame"][self.rows[cache_rows]]
        n, bs = 0, self.config.batch_size
        for cam, arr in self.tokens.items():
            images = self.ds.load_images(shard, cam)[frames]
            for i in range(0, len(images), bs):
                out, _ = self.encoder.encode(images[i : i + bs])
                arr[cache_rows[i : i + bs]] = out.cpu().numpy().astype(np.float16)
                n += len(out)
                if on_batch is not None:
                    on_batch(len(out))
            arr.flush()
        return n


def build_encoder(config: EmbedConfig, ds: Dataset) -> Any:
    """The image encoder the config names, at the dataset's render size."""

    spec = EncoderSpec(config.encoder_name, config.encoder_weights, ds.render.width, config.seed,
                       dict(config.encoder_kwargs))
    return spec.build(config.device, config.bf16(resolve_device(config.device)))


def open_cache_writer(config: EmbedConfig) -> CacheWriter:
    """A :class:`CacheWriter` with its own encoder built from the config (what each Ray actor holds)."""
    ds = Dataset(config.dataset)
    return CacheWriter(config, build_encoder(config, ds), ds)


def cache_bytes(shape: tuple[int, ...], cameras: int) -> int:
    """Bytes of a float16 token cache of ``shape`` (rows, tokens, dim) per camera."""
    return int(np.prod(shape)) * 2 * cameras


def check_disk(out: Path, files: list[Path], shape: tuple[int, ...], announce: bool = True) -> int:
    """Print the cache size this run needs and refuse, before any work, when the disk under ``out`` cannot hold it.

    Memmaps are sparse until written, so the need is the full size less what the files already occupy (a resume).
    """
    total = cache_bytes(shape, len(files))
    held = sum(f.stat().st_blocks * 512 for f in files if f.is_file())
    need = max(total - held, 0)
    free = shutil.disk_usage(out).free
    if announce:
        print(f"feature cache: {shape[0]} rows x {len(files)} camera(s) x {shape[1]} tokens x {shape[2]} float16 = "
              f"{total / 1e9:.2f} GB ({need / 1e9:.2f} GB still to write, {free / 1e9:.1f} GB free at {out})",
              flush=True)
    if need > free:
        raise OSError(f"the feature cache needs {need / 1e9:.1f} GB more but only {free / 1e9:.1f} GB are free at "
                      f"{out}; options: --out on a larger disk, --kept-only (dedup keeps about half the frames), "
                      "fewer --cameras, or a lower collection resolution (tokens grow with the square of the side)")
    return need


def _embed_shards(config: EmbedConfig, ds: Dataset, enc: Any, meta: dict[str, Any], rows: np.ndarray,
                  done: np.ndarray, progress: bool) -> None:
    shape = (len(rows), meta["tokens"], meta["dim"])
    check_disk(config.out, [config.out / f"tokens_{c}.npy" for c in meta["cameras"]], shape, progress)
    for c in meta["cameras"]:
        _open_tokens(config.out / f"tokens_{c}.npy", shape)  # created here, before any worker opens them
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
        _save_atomic(config.out / "done.npy", done)
    bar.close()
    if not (config.out / "done.npy").is_file():  # a dataset with no shards
        _save_atomic(config.out / "done.npy", done)


class EmbedActor:
    """A Ray actor (:func:`~.ray_jobs.ray_actor_map`) holding one encoder; embeds whole shards into the cache."""

    def __init__(self, config_dict: dict[str, Any], threads: int) -> None:
        torch.set_num_threads(threads)
        self.config = EmbedConfig(**config_dict)
        self.writer = open_cache_writer(self.config)
        want = self.writer.meta["encoder"]["fingerprint"]
        if self.writer.encoder.fingerprint != want:
            raise RuntimeError(f"the Ray worker's encoder has fingerprint {self.writer.encoder.fingerprint}, the cache "
                               f"was started with {want}: the worker builds its encoder from the EmbedConfig, so "
                               "pass the encoder's settings (weights, seed, encoder_kwargs) in the config")

    def embed_shard(self, shard: int) -> tuple[int, int]:
        return shard, self.writer.embed_shard(shard)
