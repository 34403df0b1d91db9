"""Token batches for head training: 16-bit all the way to the device, gathered in one pass.

A training batch is ``(2B, 2, T, D)`` patch tokens (B better states, then B worse; view 0 the gripper camera, view 1
one of the second-view cameras per pair). At 224 px and B = 512 that is 154M values, so how it is moved decides the
training speed: the head's own arithmetic is small. Two storages:

* **resident**: every used camera's cache rows in one ``(C*R, T, D)`` torch tensor on the training device, in the
  dtype the head computes in (bfloat16 under autocast, else float16). A batch is one ``index_select`` whose result
  is already ``(2B, 2, T, D)`` (views interleaved), with no host copy at all. Chosen when the cache fits the memory
  budget (half the free RAM, or half the free GPU memory).
* **memmap**: rows are read from the float16 memmaps into one reusable host buffer (pinned on CUDA), copied with
  ``non_blocking=True`` and converted on the device. A prefetch thread keeps one batch ahead.

Tokens are never converted to float32 on the host.
"""

from __future__ import annotations

import logging
import os
from functools import cache
from typing import Any

import numpy as np
import torch

log = logging.getLogger(__name__)

STORAGES = ("auto", "resident", "memmap")


@cache
def cpu_has_fast_bf16() -> bool:
    """Whether this CPU has native bfloat16 matrix instructions (AVX512-BF16 or AMX), probed once."""
    try:
        if torch.ops.mkldnn._is_mkldnn_bf16_supported():
            flags = open("/proc/cpuinfo").read() if os.path.exists("/proc/cpuinfo") else ""
            return not flags or any(f in flags for f in ("avx512_bf16", "amx_bf16"))
    except (AttributeError, RuntimeError):
        pass
    return False


def compute_dtype(precision: str, device: torch.device) -> torch.dtype:
    """The head's autocast dtype: bfloat16 on CUDA and on CPUs with native bf16, float32 otherwise."""
    if precision not in ("auto", "bf16", "fp32"):
        raise ValueError(f"unknown precision {precision!r}; use auto, bf16 or fp32")
    if precision == "fp32":
        return torch.float32
    if precision == "bf16" or device.type == "cuda" or cpu_has_fast_bf16():
        return torch.bfloat16
    return torch.float32


def _free_bytes(device: torch.device) -> int:
    if device.type == "cuda":
        return int(torch.cuda.mem_get_info(device)[0])
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 0


class TokenBatcher:
    """Gathers token batches for pairs from a :class:`~rewarding_dino_gym.embed.FeatureCache`.

    Args:
        cache: the feature cache.
        gripper: view 0's camera; ``second_views``: the cameras view 1 is drawn from (``PairBatch.second_view``).
        device: where the head trains. ``dtype``: the head's compute dtype (:func:`compute_dtype`).
        storage: "resident", "memmap" or "auto" (resident when it fits ``budget_bytes``, default half the free
            memory of ``device``).
    """

    def __init__(self, cache: Any, gripper: str, second_views: list[str], device: torch.device,
                 dtype: torch.dtype = torch.float32, storage: str = "auto", budget_bytes: int | None = None) -> None:
        if storage not in STORAGES:
            raise ValueError(f"unknown token storage {storage!r}; use {', '.join(STORAGES)}")
        self.cache, self.gripper, self.second_views = cache, gripper, list(second_views)
        self.cameras = [gripper, *self.second_views]
        self.device = torch.device(device)
        self.token_dtype = torch.bfloat16 if dtype == torch.bfloat16 else torch.float16
        first = cache.tokens[gripper]
        self.rows, self.token_shape = int(first.shape[0]), tuple(first.shape[1:])
        need = len(self.cameras) * self.rows * int(np.prod(self.token_shape)) * 2
        budget = budget_bytes if budget_bytes is not None else _free_bytes(self.device) // 2
        self.storage = storage if storage != "auto" else ("resident" if need <= budget else "memmap")
        log.info("token storage: %s (%.2f GB needed, budget %.2f GB)", self.storage, need / 1e9, budget / 1e9)
        self.resident = self._load_resident() if self.storage == "resident" else None
        self._buffer: torch.Tensor | None = None  # the pinned host buffer of the CUDA memmap path
        self._stream: Any = None

    def _load_resident(self) -> torch.Tensor:
        out = torch.empty((len(self.cameras) * self.rows, *self.token_shape), dtype=self.token_dtype,
                          device=self.device)
        chunk = 1024
        for c, cam in enumerate(self.cameras):
            src = self.cache.tokens[cam]
            for i in range(0, self.rows, chunk):  # chunked: never a float32 (or whole-cache) host copy
                part = torch.from_numpy(np.array(src[i : i + chunk]))  # a writable copy of one chunk
                out[c * self.rows + i : c * self.rows + i + len(part)] = part.to(self.device).to(self.token_dtype)
        return out

    def _flat_index(self, batch: Any) -> np.ndarray:
        """Row of each (state, view) in the camera-major resident layout, views interleaved per state."""
        rows = self.cache.cache_rows(np.concatenate([batch.better, batch.worse]))
        second = np.concatenate([batch.second_view, batch.second_view]).astype(np.int64)
        return np.stack([rows, (1 + second) * self.rows + rows], axis=1).reshape(-1)

    def gather(self, batch: Any) -> torch.Tensor:
        """Tokens ``(2B, 2, T, D)`` on the device in the head's 16-bit dtype (better states first)."""
        flat = self._flat_index(batch)
        n = len(flat) // 2
        if self.resident is not None:
            idx = torch.from_numpy(flat).to(self.device)
            return self.resident.index_select(0, idx).view(n, 2, *self.token_shape)
        return self._gather_memmap(flat, n)

    def _fill(self, buf: np.ndarray, flat: np.ndarray) -> None:
        cam = flat // self.rows
        for c, name in enumerate(self.cameras):
            sel = np.flatnonzero(cam == c)
            if len(sel):
                rows = flat[sel] - c * self.rows
                order = np.argsort(rows, kind="stable")  # sorted reads are kinder to the page cache
                buf[sel[order]] = self.cache.tokens[name][rows[order]]

    def _gather_memmap(self, flat: np.ndarray, n: int) -> torch.Tensor:
        shape = (n, 2, *self.token_shape)
        if self.device.type != "cuda":
            host = np.empty((len(flat), *self.token_shape), np.float16)  # a fresh buffer: the prefetch thread
            self._fill(host, flat)  # fills the next batch while this one trains
            t = torch.from_numpy(host)
            return (t if self.token_dtype == torch.float16 else t.to(self.token_dtype)).view(shape)
        if self._buffer is None or self._buffer.shape[0] != len(flat):
            self._buffer = torch.empty((len(flat), *self.token_shape), dtype=torch.float16, pin_memory=True)
            self._stream = torch.cuda.Stream(self.device)
        self._fill(self._buffer.numpy(), flat)
        with torch.cuda.stream(self._stream):  # the copy overlaps the training step running on the main stream
            out = self._buffer.to(self.device, non_blocking=True).to(self.token_dtype)
            out.record_stream(torch.cuda.default_stream(self.device))
        self._stream.synchronize()  # waits for this copy only; then the pinned buffer may be refilled
        return out.view(shape)
