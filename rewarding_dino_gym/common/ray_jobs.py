"""Ray plumbing for the pipeline's independent units: the same command on a laptop (a local cluster) or a cluster.

(``ddp.py`` is the other kind of distribution: torch DDP for training.) Collection chunks (task, chunk) and
embedding shards are independent units whose output depends only on the unit, so they run as Ray tasks
(collection: :func:`ray_imap_unordered`) or on Ray actors that each hold state such as an encoder (embedding:
:func:`ray_actor_map`, with the actor class the embedding stage defines). This module knows no stage. The driver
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
FORWARDED_ENV = ("MUJOCO_GL", "HF_HUB_OFFLINE", "PYOPENGL_PLATFORM", "RDINO_DINOV3_WEIGHTS", "RDINO_DINOV2_WEIGHTS")


def init_ray(address: str | None = None) -> Any:
    """``ray`` initialised (local cluster when ``address`` is None), with the driver's rendering/hub env forwarded.

    Args:
        address: a cluster to join (``"auto"``, ``"ray://host:10001"``); None: start a local one.

    Returns:
        The ``ray`` module (already initialised: left as it is).

    Raises:
        ImportError: Ray is not installed.
    """
    try:
        import ray  # the optional [distributed] extra, imported only for --ray
    except ImportError as e:
        raise ImportError("--ray needs Ray: pip install -e \".[distributed]\" (or pip install 'ray>=2.9')") from e
    if not ray.is_initialized():
        env = {k: os.environ[k] for k in FORWARDED_ENV if k in os.environ}
        ray.init(address=address, include_dashboard=False, log_to_driver=False,
                 runtime_env={"env_vars": env} if env else None)
    return ray


def ray_imap_unordered(fn: Callable[[Any], Any], jobs: Iterable[Any], address: str | None = None,
                       num_cpus: float = 1) -> Iterator[Any]:
    """``fn(job)`` for every job as Ray tasks; results in completion order (like ``Pool.imap_unordered``).

    Args:
        fn: the unit of work (picklable).
        jobs: its arguments, one task each.
        address: as for :func:`init_ray`.
        num_cpus: CPUs each task reserves.

    Yields:
        Each job's result, as it completes.
    """
    ray = init_ray(address)
    remote = ray.remote(num_cpus=num_cpus, max_retries=2)(fn)
    pending = [remote.remote(job) for job in jobs]
    while pending:
        done, pending = ray.wait(pending, num_returns=1)
        yield ray.get(done[0])


def ray_actor_map(actor_cls: type, init_args: tuple, jobs: list[Any], address: str | None, workers: int,
                  threads: int, method: str = "run") -> Iterator[Any]:
    """``actor.<method>(job)`` for every job on up to ``workers`` Ray actors, each fed its next job as it finishes.

    Args:
        actor_cls: the actor class (it holds the state, e.g. an encoder).
        init_args: ``actor_cls(*init_args)`` builds each actor.
        jobs: the jobs.
        address: as for :func:`init_ray`.
        workers: the most actors to start.
        threads: CPUs each actor reserves.
        method: the actor method each job is passed to.

    Yields:
        Each job's result, in completion order (the actors are killed after the last).
    """
    ray = init_ray(address)
    remote_cls = ray.remote(num_cpus=threads)(actor_cls)
    actors = [remote_cls.remote(*init_args) for _ in range(max(1, min(workers, len(jobs))))]
    pending: dict[Any, Any] = {}
    queue = list(jobs)
    for actor in actors:
        if queue:
            pending[getattr(actor, method).remote(queue.pop(0))] = actor
    while pending:
        (ref,), _ = ray.wait(list(pending), num_returns=1)
        actor = pending.pop(ref)
        if queue:
            pending[getattr(actor, method).remote(queue.pop(0))] = actor
        yield ray.get(ref)
    for actor in actors:
        ray.kill(actor)
