"""``rdino train`` under ``torchrun``: data-parallel training where each rank owns some tasks.

Pairs are always within one task, so the training tasks are split round-robin into ``world_size`` groups and
rank ``r`` samples its share of every global batch (``batch_size / world_size`` pairs) from group ``r`` only,
with its own RNG stream: a rank reads only its own tasks' rows of the cache (memory-mapped). Gradients are
averaged across ranks by ``DistributedDataParallel`` (gloo on CPU, NCCL on CUDA), which makes the update that of
the mean loss over the global batch; rank 0 validates, writes checkpoints and logs; every rank resumes from the
same checkpoint. A single process with ``task_partitions=world_size`` draws exactly the same global batches, so
it reproduces a distributed run (the test compares them).

    torchrun --nproc-per-node 2 -m rewarding_dino_gym.cli.main train data/train/features --out runs/ddp
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
import torch.distributed as dist
from torch.nn.parallel import DistributedDataParallel


@dataclass(frozen=True)
class DistInfo:
    """This process's place in a distributed run.

    Attributes:
        rank: the global rank (0: the main one).
        world_size: the number of ranks (1: not distributed).
        local_rank: the rank on this machine (its GPU index).

    Example:
        >>> DistInfo().enabled, DistInfo(rank=1, world_size=2).is_main
        (False, False)
    """

    rank: int = 0
    world_size: int = 1
    local_rank: int = 0

    @property
    def enabled(self) -> bool:
        """Whether the run is distributed (more than one rank)."""
        return self.world_size > 1

    @property
    def is_main(self) -> bool:
        """Whether this is rank 0 (it validates, saves and logs)."""
        return self.rank == 0


def launched_by_torchrun() -> DistInfo:
    """Rank and world size from torchrun's environment (WORLD_SIZE, RANK, LOCAL_RANK), else a single rank.

    Returns:
        This process's :class:`DistInfo`.
    """
    world = int(os.environ.get("WORLD_SIZE", "1"))
    return DistInfo(int(os.environ.get("RANK", "0")), world, int(os.environ.get("LOCAL_RANK", "0")))


def init_process_group(info: DistInfo, device: Any) -> None:
    """Join the process group (NCCL on CUDA, gloo otherwise) when distributed and not joined yet.

    Args:
        info: this process's rank.
        device: the training device (``torch.device``).
    """
    if info.enabled and not dist.is_initialized():
        dist.init_process_group("nccl" if device.type == "cuda" else "gloo")


def device_for(info: DistInfo, device: Any) -> Any:
    """Each rank's own GPU (``cuda:LOCAL_RANK``) when training on CUDA; the CPU otherwise.

    Args:
        info: this process's rank.
        device: the device asked for (``torch.device``).

    Returns:
        The device this rank trains on (made the current CUDA device).
    """
    if info.enabled and device.type == "cuda":
        torch.cuda.set_device(info.local_rank)
        return torch.device("cuda", info.local_rank)
    return device


def task_groups(tasks: list[int], parts: int) -> list[list[int]]:
    """Round-robin split of task indices into ``parts`` non-empty groups.

    Args:
        tasks: the task indices.
        parts: the number of groups (ranks or task partitions).

    Returns:
        The groups; group ``p`` is ``tasks[p::parts]``.

    Raises:
        ValueError: ``parts`` is below 1 or above the number of tasks.

    Example:
        >>> task_groups([0, 1, 2, 3, 4], 2)
        [[0, 2, 4], [1, 3]]
    """
    if parts < 1 or parts > len(tasks):
        raise ValueError(f"cannot split {len(tasks)} training task(s) into {parts} groups: each rank (task "
                         "partition) needs at least one task; use fewer ranks or more tasks")
    return [tasks[p::parts] for p in range(parts)]


def partition_rngs(seed: int, epoch: int, parts: int) -> list[np.random.Generator]:
    """One RNG stream per task group and epoch (the single-group stream is the historical ``[seed, epoch]``).

    Args:
        seed: the run's seed.
        epoch: the epoch.
        parts: the number of task groups.

    Returns:
        One generator per group.
    """
    if parts == 1:
        return [np.random.default_rng([seed, epoch])]
    return [np.random.default_rng([seed, epoch, p]) for p in range(parts)]


def wrap(module: Any, info: DistInfo, device: Any) -> Any:
    """``module`` in DistributedDataParallel when distributed (its parameters are broadcast from rank 0).

    Args:
        module: the ``torch.nn.Module`` to train.
        info: this process's rank.
        device: the rank's device.

    Returns:
        The DDP module, or ``module`` itself on a single rank.
    """
    if not info.enabled:
        return module

    return DistributedDataParallel(module, device_ids=[device.index] if device.type == "cuda" else None)


def mean_across_ranks(value: float, info: DistInfo, device: Any) -> float:
    """The mean of a number over all ranks (every rank must call it).

    Args:
        value: this rank's value.
        info: this process's rank.
        device: where the reduction's tensor lives (the rank's device).

    Returns:
        The mean; ``value`` itself on a single rank.
    """
    if not info.enabled:
        return value

    t = torch.tensor([value], dtype=torch.float64, device=device)
    dist.all_reduce(t)
    return float(t.item()) / info.world_size


def barrier(info: DistInfo) -> None:
    """Wait for every rank (a no-op on a single rank).

    Args:
        info: this process's rank.
    """
    if info.enabled:
        dist.barrier()


def shutdown(info: DistInfo) -> None:
    """Leave the process group (a no-op on a single rank).

    Args:
        info: this process's rank.
    """
    if info.enabled:
        if dist.is_initialized():
            dist.destroy_process_group()
