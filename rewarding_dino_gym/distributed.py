"""Running collection and embedding units on Ray: the same command on a laptop (a local cluster) or a cluster.

Collection chunks (task, chunk) and embedding shards are independent units whose output depends only on the
unit, so they run as Ray tasks (collection) or on Ray actors that each hold one encoder (embedding). The driver
keeps the resume bookkeeping: a unit counts as done when its result comes back, so a killed run resumes as the
local one does. ``ray.init()`` with no address starts a local cluster; ``address="auto"`` or ``"ray://host:10001"``
joins an existing one. On a cluster the dataset directory must be on storage every node sees (NFS, a mounted
bucket), since workers write their shards and token rows there directly.

Ray is an optional extra (``pip install -e ".[distributed]"``), imported only here and only when asked for.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Iterator
from typing import Any

# Environment every worker needs as the driver has it (offscreen GL, offline hubs, local DINOv3 weights).
FORWARDED_ENV = ("MUJOCO_GL", "HF_HUB_OFFLINE", "PYOPENGL_PLATFORM", "RDINO_DINOV3_WEIGHTS")


def init_ray(address: str | None = None) -> Any:
    """``ray`` initialised (local cluster when ``address`` is None), with the driver's rendering/hub env forwarded."""
    try:
        import ray
    except ImportError as e:
        raise ImportError("--ray needs Ray: pip install -e \".[distributed]\" (or pip install 'ray>=2.9')") from e
    if not ray.is_initialized():
        env = {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": env} if env else None)
    return ray


def ray_imap_unordered(fn: Callable[[Any], Any], jobs: Iterable[Any], address: str | None = None,
                       num_cpus: float = 1) -> Iterator[Any]:
    """``fn(job)`` for every job as Ray tasks; results in completion order (like ``Pool.imap_unordered``)."""
    ray = init_ray(address)
    remote = ray.remote(num_cpus=num_cpus, max_retries=2)(fn)
    pending = [remote.remote(job) for job in jobs]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])


class _EmbedActor:
    """Holds one image encoder and embeds whole shards into the cache's memory-mapped token files."""

    def __init__(self, config_dict: dict[str, Any], threads: int) -> None:
        import torch

        from .embed import EmbedConfig, open_cache_writer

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


def ray_embed_shards(config_dict: dict[str, Any], shards: list[int], address: str | None, workers: int,
                     threads: int) -> Iterator[tuple[int, int]]:
    """Embed ``shards`` on ``workers`` Ray actors (one encoder each); yields (shard, images) as they finish."""
    ray = init_ray(address)
    actor_cls = ray.remote(num_cpus=threads)(_EmbedActor)
    actors = [actor_cls.remote(config_dict, threads) for _ in range(max(1, min(workers, len(shards))))]
    pending: dict[Any, Any] = {}
    queue = list(shards)
    for actor in actors:
        if queue:
            pending[actor.embed_shard.remote(queue.pop(0))] = actor
    while pending:
        (ref,), _ = ray.wait(list(pending), num_returns=1)
        actor = pending.pop(ref)
        if queue:
            pending[actor.embed_shard.remote(queue.pop(0))] = actor
        yield ray.get(ref)
    for actor in actors:
        ray.kill(actor)
