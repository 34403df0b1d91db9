"""Reward-quality metrics (paper, "Reward Quality Metrics" and "Probabilistic Interpretation").

Pure functions on arrays: pairwise accuracy (overall and stratified by |dr|), Kendall tau-b per trajectory,
and calibration of P(s0 > s1) from the score difference (temperature scaling, isotonic regression, ECE).
"""

from __future__ import annotations

import numpy as np
from scipy.stats import kendalltau, rankdata, spearmanr

from rewarding_dino_gym.common.defaults import DEFAULT_MIN_DELTA
from rewarding_dino_gym.model.calibration import Calibrator, _sigmoid, fit_temperature  # noqa: F401  (re-exported)

DELTA_BINS = (0.01, 0.02, 0.04, 0.06, 0.1, 0.2, 0.3, 0.5, 0.7, 1.0 + 1e-9)


def pairwise_accuracy(score_a: np.ndarray, score_b: np.ndarray, reward_a: np.ndarray, reward_b: np.ndarray) -> float:
    """Fraction of pairs ordered as the rewards order them; a tied score counts half (a coin flip).

    Args:
        score_a: the pairs' first scores.
        score_b: their second scores.
        reward_a: the first states' rewards.
        reward_b: the second states' rewards.

    Returns:
        The accuracy in [0, 1]; NaN for no pairs.

    Example:
        >>> pairwise_accuracy(np.array([1.0, 0.0, 2.0]), np.array([0.0, 1.0, 2.0]),
        ...                   np.array([1.0, 1.0, 1.0]), np.array([0.0, 0.0, 0.0]))
        0.5
    """
    sign_s = np.sign(score_a - score_b)
    sign_r = np.sign(reward_a - reward_b)
    if len(sign_r) == 0:
        return float("nan")
    return float(np.mean(np.where(sign_s == 0, 0.5, (sign_s == sign_r).astype(float))))


def stratified_accuracy(score_a: np.ndarray, score_b: np.ndarray, reward_a: np.ndarray, reward_b: np.ndarray,
                        bins: tuple[float, ...] = DELTA_BINS) -> list[dict[str, float]]:
    """Pairwise accuracy per bin of |dr|.

    Args:
        score_a: the pairs' first scores.
        score_b: their second scores.
        reward_a: the first states' rewards.
        reward_b: the second states' rewards.
        bins: the bins' edges, each bin ``[lo, hi)``.

    Returns:
        One row per bin: ``lo``, ``hi``, ``pairs``, ``accuracy`` (NaN for an empty bin).
    """
    dr = np.abs(reward_a - reward_b)
    out = []
    for lo, hi in zip(bins[:-1], bins[1:]):
        m = (dr >= lo) & (dr < hi)
        acc = pairwise_accuracy(score_a[m], score_b[m], reward_a[m], reward_b[m]) if m.any() else float("nan")
        out.append({"lo": float(lo), "hi": float(min(hi, 1.0)), "pairs": int(m.sum()), "accuracy": acc})
    return out


def kendall_tau_b(x: np.ndarray, y: np.ndarray) -> float:
    """Kendall's tau-b (ties handled).

    Args:
        x: one sequence (e.g. a trajectory's scores).
        y: the other (its rewards).

    Returns:
        tau-b in [-1, 1]; NaN when either sequence is constant or shorter than 2.

    Example:
        >>> round(kendall_tau_b(np.array([1.0, 2.0, 3.0]), np.array([0.1, 0.3, 0.2])), 4)
        0.3333
    """
    if len(x) < 2 or np.all(x == x[0]) or np.all(y == y[0]):
        return float("nan")
    return float(kendalltau(x, y, variant="b").statistic)


def sample_pairs(groups: np.ndarray, reward: np.ndarray, n: int, rng: np.random.Generator,
                 min_delta: float = DEFAULT_MIN_DELTA, oriented: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Up to n random pairs within each group with |dr| >= min_delta.

    Args:
        groups: each row's group (a task, a trajectory).
        reward: each row's reward.
        n: the most pairs per group.
        rng: draws them.
        min_delta: the smallest reward difference kept.
        oriented: put the higher-reward row first; else the order is random.

    Returns:
        ``(a, b)`` row indices of the pairs, every group's concatenated.
    """
    a_all, b_all = [], []
    for g in np.unique(groups):
        rows = np.flatnonzero(groups == g)
        if len(rows) < 2:
            continue
        i, j = rows[rng.integers(0, len(rows), 4 * n)], rows[rng.integers(0, len(rows), 4 * n)]
        ok = np.abs(reward[i] - reward[j]) >= min_delta
        i, j = i[ok][:n], j[ok][:n]
        if oriented:
            swap = reward[i] < reward[j]
            i, j = np.where(swap, j, i), np.where(swap, i, j)
        a_all.append(i)
        b_all.append(j)
    if not a_all:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    return np.concatenate(a_all), np.concatenate(b_all)


def expected_calibration_error(prob: np.ndarray, y: np.ndarray, n_bins: int = 15) -> tuple[float, list[dict]]:
    """ECE over ``n_bins`` equal-width bins of predicted probability; also the reliability table.

    Args:
        prob: predicted probabilities.
        y: outcomes (0 or 1).
        n_bins: the bins.

    Returns:
        ``(ece, table)``: the table has one row per bin (``lo``, ``hi``, ``count``, ``confidence``,
        ``frequency``; None where the bin is empty).
    """
    edges = np.linspace(0, 1, n_bins + 1)
    idx = np.clip(np.digitize(prob, edges[1:-1]), 0, n_bins - 1)
    ece, table = 0.0, []
    for b in range(n_bins):
        m = idx == b
        if not m.any():
            table.append({"lo": float(edges[b]), "hi": float(edges[b + 1]), "count": 0, "confidence": None,
                          "frequency": None})
            continue
        conf, freq = float(prob[m].mean()), float(y[m].mean())
        ece += m.mean() * abs(conf - freq)
        table.append({"lo": float(edges[b]), "hi": float(edges[b + 1]), "count": int(m.sum()), "confidence": conf,
                      "frequency": freq})
    return float(ece), table


def value_order_correlation(scores: np.ndarray, steps: np.ndarray) -> float:
    """VOC: Spearman's rank correlation of the predicted values with time along one trajectory (GVL, ReWiND and
    Robometer report it on successful expert trajectories).

    Args:
        scores: the trajectory's scores.
        steps: their steps.

    Returns:
        rho; NaN when either is constant or the trajectory has fewer than 3 states.
    """
    if len(scores) < 3 or np.ptp(scores) == 0 or np.ptp(steps) == 0:
        return float("nan")
    return float(spearmanr(scores, steps).statistic)


def overrating(scores: np.ndarray, reward: np.ndarray, subset: np.ndarray) -> float:
    """How far ``subset``'s states rank higher by score than by reward among all the given states: the mean, over
    the subset, of (score percentile - reward percentile), in [-1, 1]. Positive: the model overrates those
    states relative to the rest (the failure a learned potential shows on the states a learning policy visits).

    Args:
        scores: every state's score.
        reward: every state's reward.
        subset: a boolean mask of the states asked about.

    Returns:
        The mean percentile gap; NaN with fewer than 2 states or an empty subset.

    Example:
        >>> overrating(np.array([0.0, 1.0, 2.0]), np.array([2.0, 1.0, 0.0]), np.array([False, False, True]))
        1.0
    """
    n = len(scores)
    if n < 2 or not subset.any():
        return float("nan")
    pct = lambda x: (rankdata(x) - 1) / (n - 1)  # noqa: E731  (average ranks: ties share a percentile)
    return float(np.mean(pct(scores)[subset] - pct(reward)[subset]))
