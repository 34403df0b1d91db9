"""A gymnasium ``AsyncVectorEnv`` step whose frames are encoded group by group while later groups still step.

A shaped vector step has two phases that, done one after the other, leave part of the machine idle in each: the
workers render (the main process waits), then the main process encodes every frame (the workers wait).
:func:`overlapped_step` sends the actions to the sub-envs in groups: group k+1 starts when group k's results are
in, and the main process encodes group k's frames (on one thread) while group k+1 steps. Each group's frames are
encoded once, straight from its sub-envs' own info dicts (they never enter gymnasium's batched info), and the step
returns what ``AsyncVectorEnv.step`` returns, every sub-env stepped with its own action exactly once: the same
transitions, observations and infos, and (up to float rounding of a smaller encoder batch) the same potentials as
the one-pass path (tested, both autoreset modes).

**Off by default** (``PBRSVectorWrapper(overlap_groups=1)``): slower on 2 cores in every form measured
(docs/results/benchmarks.md, "Roofline of a shaped env step"); measure with
``benchmarks/bench_roofline.py --overlap N`` before turning it on. It drives ``AsyncVectorEnv``'s own pipes and
bookkeeping (gymnasium 1.x: ``parent_pipes``, ``_state``, ``_add_info``, ``_raise_if_errors``), so it runs only on
that exact class.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from copy import deepcopy
from typing import Any

import numpy as np
import torch
from gymnasium.error import AlreadyPendingCallError
from gymnasium.vector import AsyncVectorEnv
from gymnasium.vector.async_vector_env import AsyncState
from gymnasium.vector.utils import concatenate, iterate

from rewarding_dino_gym.shaping.pbrs import FRAMES_KEY, no_frames_error

#: sub-env groups per vector step by default: 1, one encoder pass after every sub-env stepped (see above)
DEFAULT_OVERLAP_GROUPS = 1

#: torch threads for the encoder while workers step beside it: more would spin at OpenMP barriers on the cores
#: the workers need (measured on 2 cores: with 1 or 2 threads the overlapped step was slower than one pass)
_SHARED_THREADS = 1

Frames = list[np.ndarray]
Encode = Callable[[list[Frames]], torch.Tensor]


def can_overlap(env: Any) -> bool:
    """Whether :func:`overlapped_step` can drive a vector env.

    Args:
        env: any vector env.

    Returns:
        True only for gymnasium's own ``AsyncVectorEnv`` (not a subclass) with the internals the step drives.
    """
    return type(env) is AsyncVectorEnv and all(hasattr(env, a) for a in ("parent_pipes", "_add_info", "_state"))


def default_overlap(env: Any, groups: int | None) -> int:
    """The overlap groups a wrapper uses.

    Args:
        env: the vector env the wrapper shapes.
        groups: the ``overlap_groups=`` argument; None: the default (:data:`DEFAULT_OVERLAP_GROUPS` where
            :func:`can_overlap`, else 1).

    Returns:
        The number of groups.

    Raises:
        ValueError: ``groups`` < 1, or > 1 for an env :func:`overlapped_step` cannot drive.

    Example:
        >>> default_overlap(object(), None), default_overlap(object(), 1)
        (1, 1)
    """
    if groups is None:
        return DEFAULT_OVERLAP_GROUPS if can_overlap(env) else 1
    groups_of(1, groups)  # checks groups >= 1
    if groups > 1 and not can_overlap(env):
        raise ValueError(f"overlap_groups={groups} needs a gymnasium AsyncVectorEnv, got {type(env).__name__}: "
                         "pass overlap_groups=1 (or None) for other vector envs")
    return groups


def groups_of(n: int, groups: int) -> list[np.ndarray]:
    """Sub-env indices in contiguous, near-equal groups.

    Args:
        n: the number of sub-envs.
        groups: the number of groups (fewer when ``n < groups``).

    Returns:
        The groups' index arrays, in order.

    Raises:
        ValueError: ``groups`` < 1.

    Example:
        >>> [g.tolist() for g in groups_of(5, 2)], len(groups_of(2, 4))
        ([[0, 1, 2], [3, 4]], 2)
    """
    if groups < 1:
        raise ValueError(f"overlap_groups must be >= 1 (1: no overlap), got {groups}")
    return [g for g in np.array_split(np.arange(n), min(groups, n)) if len(g)]


def overlapped_step(env: AsyncVectorEnv, actions: Any, encode: Encode, groups: int
                    ) -> tuple[tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict], torch.Tensor,
                               dict[int, torch.Tensor]]:
    """``env.step(actions)``, encoding each group's frames while the next group steps.

    Args:
        env: gymnasium's ``AsyncVectorEnv`` (:func:`can_overlap`), its sub-envs putting their frames in their
            infos.
        actions: the batched actions, one per sub-env.
        encode: one encoder pass over a list of frame sets (one per sub-env state): tokens ``(M, V, T, D)``.
        groups: the number of groups (1: step every sub-env, then encode once).

    Returns:
        The step's ``(obs, rewards, terminated, truncated, info)`` (``info`` without the frames),
        the tokens ``(N, V, T, D)`` of every sub-env's current frames (after an autoreset: the new episode's),
        and, for the sub-envs a ``SAME_STEP`` autoreset reset in this step, the tokens ``(1, V, T, D)`` of the
        state they reached (``info["final_info"]``'s frames).

    Raises:
        AlreadyPendingCallError: the env is waiting for another call.
        ValueError: ``groups`` < 1.
        RuntimeError: a sub-env's info holds no rendered frames (wrap each sub-env in
            :class:`~rewarding_dino_gym.shaping.views.RenderViews`).
    """
    env._assert_is_running()
    if env._state != AsyncState.DEFAULT:
        raise AlreadyPendingCallError(f"Calling `step` while waiting for a pending call to `{env._state.value}` "
                                      "to complete.", str(env._state.value))
    acts, parts = list(iterate(env.action_space, actions)), groups_of(env.num_envs, groups)
    results: list[Any] = [None] * env.num_envs
    successes = [True] * env.num_envs  # sub-envs never sent a step (after a failure) count as fine
    current: list[torch.Tensor | None] = [None] * env.num_envs
    final: dict[int, torch.Tensor] = {}
    sent = list(parts[0])
    _send(env, parts[0], acts)
    env._state = AsyncState.WAITING_STEP
    try:
        for k, part in enumerate(parts):
            for i in part:
                results[i], successes[i] = env.parent_pipes[i].recv()
            if not all(successes[i] for i in part):
                break  # raised below, once the failed workers' errors are read
            if k + 1 < len(parts):
                _send(env, parts[k + 1], acts)  # the next group steps while this one is encoded
                sent += list(parts[k + 1])
                with _threads(_SHARED_THREADS):  # leave the other cores to the stepping workers
                    _encode_group(part, results, encode, current, final)
            else:
                _encode_group(part, results, encode, current, final)  # nothing else runs: every thread
    except BaseException:
        # the encoder failed (or an interrupt): collect what the workers still owe, so the env stays usable
        for i in sent:
            if results[i] is None:
                results[i], successes[i] = env.parent_pipes[i].recv()
        env._state = AsyncState.DEFAULT
        raise
    env._raise_if_errors(successes)
    return _assemble(env, results), torch.cat(current, dim=0), final  # type: ignore[arg-type]


@contextmanager
def _threads(n: int) -> Iterator[None]:
    before = torch.get_num_threads()
    torch.set_num_threads(min(n, before))
    try:
        yield
    finally:
        torch.set_num_threads(before)


def _send(env: AsyncVectorEnv, part: Sequence[int], acts: list[Any]) -> None:
    for i in part:
        env.parent_pipes[i].send(("step", acts[i]))


def _encode_group(part: Sequence[int], results: list[Any], encode: Encode, current: list[torch.Tensor | None],
                  final: dict[int, torch.Tensor]) -> None:
    """One encoder pass over a group's frames (reached states of SAME_STEP resets first), popped from the infos."""
    sets, owners = [], []
    for i in part:
        info = results[i][4]
        reached = info.get("final_info")
        if isinstance(reached, dict) and FRAMES_KEY in reached:
            sets.append(reached.pop(FRAMES_KEY))
            owners.append(("final", i))
        if FRAMES_KEY not in info:
            raise no_frames_error("step", [int(i)])
        sets.append(info.pop(FRAMES_KEY))
        owners.append(("current", i))
    tokens = encode(sets)
    for (kind, i), t in zip(owners, tokens.split(1, dim=0)):
        if kind == "final":
            final[i] = t
        else:
            current[i] = t


def _assemble(env: AsyncVectorEnv, results: list[Any]) -> tuple[Any, np.ndarray, np.ndarray, np.ndarray, dict]:
    """What ``AsyncVectorEnv.step_wait`` returns, from the sub-envs' results in index order."""
    infos: dict[str, Any] = {}
    for i, r in enumerate(results):
        infos = env._add_info(infos, r[4], i)
    if not env.shared_memory:
        env.observations = concatenate(env.single_observation_space, [r[0] for r in results], env.observations)
    env._state = AsyncState.DEFAULT
    return (deepcopy(env.observations) if env.copy else env.observations,
            np.array([r[1] for r in results], dtype=np.float64), np.array([r[2] for r in results], dtype=np.bool_),
            np.array([r[3] for r in results], dtype=np.bool_), infos)
