"""The feature cache's files: the memory-mapped token files, atomic index writes, the shard writer, disk checks.

Split from :mod:`.embed` (which re-exports these names): :class:`CacheWriter` is the unit of embedding every
runner shares (local and Ray actors alike), and :func:`check_disk` refuses a cache the disk cannot hold before any
work starts.
"""

from __future__ import annotations

import json
import shutil
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from rewarding_dino_gym.collect.dataset import Dataset

if TYPE_CHECKING:  # the config type only: embed imports this module
    from rewarding_dino_gym.features.embed import EmbedConfig

CACHE_NAME = "cache.json"


def open_tokens(path: Path, shape: tuple[int, ...]) -> np.memmap:
    """A token file opened for writing (created float16 when missing); refuses one of another shape."""
    if path.is_file():
        arr = np.load(path, mmap_mode="r+")
        if arr.shape != shape:
            raise ValueError(f"{path} has shape {arr.shape}, expected {shape}; delete the cache to rebuild it")
        return arr
    return np.lib.format.open_memmap(path, mode="w+", dtype=np.float16, shape=shape)


def save_atomic(path: Path, arr: np.ndarray) -> None:
    """``np.save`` through a temporary file and a rename, so a killed run never leaves a torn file."""
    tmp = path.with_suffix(".tmp.npy")
    np.save(tmp, arr)
    tmp.replace(path)


class CacheWriter:
    """Writes one shard's token rows (every camera) into a prepared cache's memory-mapped files.

    The unit of embedding: a shard's rows depend only on its images and the encoder, so local runs and Ray
    actors (:mod:`.ray_jobs`) use this same writer, and any process may write any shard.

    Args:
        config: the run's config (its ``out`` holds the prepared ``cache.json`` and ``rows.npy``).
        encoder: the image encoder.
        ds: the dataset, when already open; None: opened from ``config.dataset``.

    Raises:
        ValueError: a token file exists with another shape than the cache's (delete the cache to rebuild it).
    """

    def __init__(self, config: EmbedConfig, encoder: Any, ds: Dataset | None = None) -> None:
        self.config, self.encoder = config, encoder
        self.ds = ds or Dataset(config.dataset)
        self.meta = meta = json.loads((config.out / CACHE_NAME).read_text())
        self.rows = np.load(config.out / "rows.npy")
        shape = (len(self.rows), meta["tokens"], meta["dim"])
        self.tokens = {c: open_tokens(config.out / f"tokens_{c}.npy", shape) for c in meta["cameras"]}
        self.shard_of = self.ds.index["shard"][self.rows]

    def images_in(self, shards: list[int]) -> int:
        """The images embedding some shards takes.

        Args:
            shards: shard numbers.

        Returns:
            Their cached rows times the cameras.
        """
        return int(np.isin(self.shard_of, shards).sum()) * len(self.tokens)

    def embed_shard(self, shard: int, on_batch: Callable[[int], None] | None = None) -> int:
        """Encode and write every cached row of a shard, every camera, and flush the token files.

        Args:
            shard: the shard number.
            on_batch: called with each batch's number of images (a progress bar).

        Returns:
            The number of images encoded.
        """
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


def cache_bytes(shape: tuple[int, ...], cameras: int) -> int:
    """The bytes of a float16 token cache.

    Args:
        shape: ``(rows, tokens, dim)`` of each camera's file.
        cameras: the number of cameras.

    Returns:
        The total size in bytes.

    Example:
        >>> cache_bytes((1000, 16, 384), 2)
        24576000
    """
    return int(np.prod(shape)) * 2 * cameras


def check_disk(out: Path, files: list[Path], shape: tuple[int, ...], announce: bool = True) -> int:
    """Print the cache size this run needs and refuse, before any work, when the disk under ``out`` cannot hold it.

    Memmaps are sparse until written, so the need is the full size less what the files already occupy (a resume).

    Args:
        out: the cache directory (the disk it is on is measured).
        files: the token files (one per camera), existing or not.
        shape: ``(rows, tokens, dim)`` of each file.
        announce: print the size line.

    Returns:
        The bytes still to write.

    Raises:
        OSError: the disk has less free space than that.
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
