"""Per-trajectory and per-policy metrics of a task's scored dataset rows, beside the trivial baselines.

What ``rdino evaluate`` computes for one task from the dataset index and the scores: the baselines' scores
(:data:`BASELINES`), Kendall tau-b per trajectory, the expert trajectories' value-order correlation and the head
on saved-policy states. Split from :mod:`.evaluate`, which re-exports these names.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from rewarding_dino_gym.collect.dataset import POLICY_KINDS
from rewarding_dino_gym.evaluation.metrics import (
    kendall_tau_b,
    overrating,
    pairwise_accuracy,
    sample_pairs,
    value_order_correlation,
)

#: The trivial baselines every model number stands beside (their names in reports).
BASELINES = ("policy_kind", "step_index", "policy_then_step")

# the policy-kind baseline ranks random < saved policy < expert (a learning policy's states lie between)
KIND_RANK = np.array([0.0, 2.0, 1.0])


def baseline_scores(ix: dict[str, np.ndarray], rows: np.ndarray) -> dict[str, np.ndarray]:
    """The trivial baselines' scores of dataset rows: what a ranker that knows only the policy kind, the step
    index, or both (policy kind first) achieves.

    Args:
        ix: the dataset's per-frame index.
        rows: the rows to score.

    Returns:
        :data:`BASELINES` name -> scores (policy kind ranks random < saved policy < expert).
    """
    pol, step = KIND_RANK[ix["policy"][rows].astype(int)], ix["step"][rows].astype(float)
    return {"policy_kind": pol, "step_index": step, "policy_then_step": pol * 1e6 + step}


def trajectory_taus(ix: dict[str, np.ndarray], rows: np.ndarray, scores: np.ndarray) -> dict[str, list[float]]:
    """Kendall tau-b of scores against the normalised reward, per trajectory, by policy kind.

    Args:
        ix: the dataset's per-frame index.
        rows: the rows scored.
        scores: their scores.

    Returns:
        ``random``, ``expert`` (and ``policy``: saved-policy episodes, when any) -> the finite taus of their
        trajectories.
    """
    out: dict[str, list[float]] = {"random": [], "expert": []}
    traj = ix["traj"][rows]
    for t in np.unique(traj):
        m = traj == t
        kind = POLICY_KINDS[int(ix["policy"][rows][m][0])]
        out.setdefault(kind, [])
        order = np.argsort(ix["step"][rows][m])
        tau = kendall_tau_b(scores[m][order], ix["reward_norm"][rows][m][order])
        if np.isfinite(tau):
            out[kind].append(tau)
    return out


def mean_or_none(x: list[float]) -> float | None:
    """The mean of ``x``; None when it is empty (a report says "none", not nan)."""
    return float(np.mean(x)) if len(x) else None


def expert_vocs(ix: dict[str, np.ndarray], rows: np.ndarray, scores: np.ndarray) -> list[float]:
    """Value-order correlation per successful expert trajectory, up to its first success (after it, collection
    hands over to random actions, which is no longer a demonstration).

    Args:
        ix: the dataset's per-frame index.
        rows: the rows scored.
        scores: their scores.

    Returns:
        The finite VOCs (expert trajectories that never succeed have none).
    """
    out = []
    traj, pol = ix["traj"][rows], ix["policy"][rows]
    for t in np.unique(traj[pol == 1]):
        m = np.flatnonzero(traj == t)
        m = m[np.argsort(ix["step"][rows][m])]
        hit = np.flatnonzero(ix["success"][rows][m])
        if len(hit):
            voc = value_order_correlation(scores[m[: hit[0] + 1]], ix["step"][rows][m[: hit[0] + 1]])
            if np.isfinite(voc):
                out.append(voc)
    return out


def policy_states(ix: dict[str, np.ndarray], rows: np.ndarray, s: np.ndarray, base: dict[str, np.ndarray],
                  n_pairs: int, rng: np.random.Generator) -> dict[str, Any] | None:
    """The head on saved-policy states (collected with ``--policies``; hold out the policies it trained on):
    pairwise accuracy among them (model and baselines), and how much it overrates them against the task's random
    and expert states.

    Args:
        ix: the dataset's per-frame index.
        rows: one task's rows.
        s: their model scores.
        base: their baseline scores (:func:`baseline_scores`).
        n_pairs: pairs to sample among the saved-policy states.
        rng: the pair sampling's generator.

    Returns:
        ``frames``, ``episodes``, ``pairs``, ``accuracy``, ``baselines``, ``overrating`` and the sampled pairs
        (``_pairs``, for pooling); None when the task has no saved-policy states.
    """
    mine = ix["policy"][rows] == 2
    if not mine.any():
        return None
    r = ix["reward_norm"][rows]
    a, b = sample_pairs(np.zeros(int(mine.sum())), r[mine], n_pairs, rng, oriented=True)
    a, b = np.flatnonzero(mine)[a], np.flatnonzero(mine)[b]
    return {"frames": int(mine.sum()), "episodes": int(len(np.unique(ix["traj"][rows][mine]))), "pairs": int(len(a)),
            "accuracy": pairwise_accuracy(s[a], s[b], r[a], r[b]) if len(a) else None,
            "baselines": {k: pairwise_accuracy(v[a], v[b], r[a], r[b]) for k, v in base.items()} if len(a) else {},
            "overrating": overrating(s, r, mine), "_pairs": (s[a], s[b], r[a], r[b])}
