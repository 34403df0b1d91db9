"""Token batches for head training: 16-bit all the way to the device, gathered in one pass.

A training batch is ``(2B, 2, T, D)`` patch tokens (B better states, then B worse; view 0 the gripper camera, view 1
one of the second-view cameras per pair). At 224 px and B = 512 that is 154M values, so how it is moved decides the
training speed: the head's own arithmetic is small. Two storages:

* **resident**: every used camera's cache rows in one ``(C*R, T, D)`` torch tensor on the training device, in the
  dtype the head computes in (bfloat16 under autocast, else float16). A batch is one ``index_select`` into a reused
  buffer whose result is already ``(2B, 2, T, D)`` (views interleaved), with no host copy at all. Chosen when the
  cache fits the memory budget (half the free RAM, or half the free GPU memory).
* **memmap**: rows are read from the float16 memmaps into reused host buffers (pinned on CUDA), copied with
  ``non_blocking=True`` on a side stream and converted on the device. The training loop's prefetch thread keeps up
  to two batches ahead.

Output buffers are reused (a ring): a fresh ~300 MB allocation per batch costs more in page faults than the gather
itself. Tokens are never converted to float32 on the host.
"""

from __future__ import annotations

import logging
import os
import queue
import threading
from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import torch

from rewarding_dino_gym.model.precision import cpu_has_fast_bf16, uses_bf16  # noqa: F401  (cpu_has_fast_bf16: its old home)

log = logging.getLogger(__name__)

STORAGES = ("auto", "resident", "memmap")


def compute_dtype(precision: str, device: torch.device) -> torch.dtype:
    """The head's autocast dtype under the one precision rule (:mod:`rewarding_dino_gym.model.precision`).

    Args:
        precision: ``"auto"``, ``"bf16"`` or ``"fp32"``.
        device: the training device.

    Returns:
        ``torch.bfloat16`` where that rule picks bf16, else ``torch.float32``.

    Example:
        >>> import torch
        >>> compute_dtype("fp32", torch.device("cpu"))
        torch.float32
    """
    return torch.bfloat16 if uses_bf16(precision, device) else torch.float32


def _free_bytes(device: torch.device) -> int:
    if device.type == "cuda":
        return int(torch.cuda.mem_get_info(device)[0])
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return 0


class TokenBatcher:
    """Gathers token batches for pairs from a :class:`~rewarding_dino_gym.features.embed.FeatureCache`.

    Args:
        cache: the feature cache.
        gripper: view 0's camera.
        second_views: the cameras view 1 is drawn from (``PairBatch.second_view`` indexes them).
        device: where the head trains.
        dtype: the head's compute dtype (:func:`compute_dtype`); tokens are bfloat16 for bfloat16, else float16.
        storage: "resident", "memmap" or "auto" (resident when it fits ``budget_bytes``).
        budget_bytes: the memory resident storage may take; None: half the free memory of ``device``.
        ring: reused output buffers; a gathered batch stays valid for ``ring - 1`` further gathers. Default 1
            for resident storage (the training loop gathers inline) and 4 for memmap (its prefetch thread keeps
            at most ``depth + 2 = 4`` batches alive).

    Raises:
        ValueError: an unknown ``storage``.
    """

    def __init__(self, cache: Any, gripper: str, second_views: list[str], device: torch.device,
                 dtype: torch.dtype = torch.float32, storage: str = "auto", budget_bytes: int | None = None,
                 ring: int | None = None) -> None:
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
        # resident batches are consumed before the next gather; memmap ones are prefetched two ahead
        self.ring = int(ring or (1 if self.storage == "resident" else 4))
        self._slots: list[dict[str, Any] | None] = [None] * self.ring
        self._next = 0
        self._stream: Any = None  # the CUDA copy stream of the memmap path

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
        """The tokens of a batch of pairs, on the device in the head's 16-bit dtype.

        The result lives in one of ``ring`` reused buffers: it stays valid for the next ``ring - 1`` gathers.
        Fresh 100-MB-scale allocations per batch cost more than the gather itself (page faults on every new
        mapping), so batches are written in place.

        Args:
            batch: a :class:`~rewarding_dino_gym.training.pairs.PairBatch` of B pairs.

        Returns:
            ``(2B, 2, T, D)``: the B better states, then the B worse; view 0 the gripper camera, view 1 each
            pair's second view.
        """
        flat = self._flat_index(batch)
        n = len(flat) // 2
        slot = self._slot(len(flat))
        out = slot["out"][: len(flat)]
        if self.resident is not None:
            torch.index_select(self.resident, 0, torch.from_numpy(flat).to(self.device), out=out)
        else:
            self._gather_memmap(flat, slot, out)
        return out.view(n, 2, *self.token_shape)

    def _slot(self, rows: int) -> dict[str, Any]:
        """The next ring slot, with buffers of at least ``rows`` rows (host staging only for memmap)."""
        k = self._next
        self._next = (k + 1) % self.ring
        slot = self._slots[k]
        if slot is None or slot["out"].shape[0] < rows:
            slot = {"out": torch.empty((rows, *self.token_shape), dtype=self.token_dtype, device=self.device)}
            if self.resident is None and (self.device.type == "cuda" or self.token_dtype != torch.float16):
                slot["host"] = torch.empty((rows, *self.token_shape), dtype=torch.float16,
                                           pin_memory=self.device.type == "cuda")
            self._slots[k] = slot
        return slot

    def _fill(self, buf: np.ndarray, flat: np.ndarray) -> None:
        cam = flat // self.rows
        for c, name in enumerate(self.cameras):
            sel = np.flatnonzero(cam == c)
            if len(sel):
                rows = flat[sel] - c * self.rows
                order = np.argsort(rows, kind="stable")  # sorted reads are kinder to the page cache
                buf[sel[order]] = self.cache.tokens[name][rows[order]]

    def _gather_memmap(self, flat: np.ndarray, slot: dict[str, Any], out: torch.Tensor) -> None:
        if "host" not in slot:  # CPU, float16 compute: read straight into the output
            self._fill(out.numpy(), flat)
            return
        host = slot["host"][: len(flat)]
        self._fill(host.numpy(), flat)
        if self.device.type != "cuda":
            out.copy_(host)  # float16 -> bfloat16 on the CPU, in place
            return
        if self._stream is None:
            self._stream = torch.cuda.Stream(self.device)
        with torch.cuda.stream(self._stream):  # the copy overlaps the training step running on the main stream
            out.copy_(host, non_blocking=True)
        self._stream.synchronize()  # this copy only; the pinned buffer may then be refilled


def prefetch(make: Callable[[int], Any], n: int, depth: int = 2) -> Iterator[Any]:
    """``make(i)`` for i < n, computed up to ``depth`` steps ahead on a thread (I/O overlaps compute).

    Args:
        make: builds item i.
        n: how many items.
        depth: how many finished items may wait.

    Yields:
        ``make(0)``, ``make(1)``, ..., in order; an exception ``make`` raised is raised here.

    Example:
        >>> list(prefetch(lambda i: i * i, 4))
        [0, 1, 4, 9]
    """
    q: queue.Queue = queue.Queue(maxsize=depth)

    def work() -> None:
        try:
            for i in range(n):
                q.put(make(i))
        except BaseException as e:  # surface loader errors in the training loop
            q.put(e)

    threading.Thread(target=work, daemon=True).start()
    for _ in range(n):
        item = q.get()
        if isinstance(item, BaseException):
            raise item
        yield item
