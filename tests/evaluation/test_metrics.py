"""Metrics with known answers: accuracy, Kendall tau-b, temperature fit, isotonic, ECE."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import kendalltau

from rewarding_dino_gym.evaluation.metrics import (
    Calibrator,
    expected_calibration_error,
    fit_temperature,
    kendall_tau_b,
    pairwise_accuracy,
    sample_pairs,
    stratified_accuracy,
)


def test_perfect_and_reversed_rankings():
    r = np.linspace(0, 1, 50)
    rng = np.random.default_rng(0)
    a, b = sample_pairs(np.zeros(50), r, 1000, rng)
    assert pairwise_accuracy(r[a], r[b], r[a], r[b]) == 1.0
    assert pairwise_accuracy(-r[a], -r[b], r[a], r[b]) == 0.0
    assert pairwise_accuracy(np.zeros(len(a)), np.zeros(len(a)), r[a], r[b]) == 0.5  # ties are coin flips
    assert kendall_tau_b(2 * r + 1, r) == pytest.approx(1.0)
    assert kendall_tau_b(-r, r) == pytest.approx(-1.0)
    assert np.all(np.abs(r[a] - r[b]) >= 0.01)


def test_tau_b_with_ties_matches_scipy():
    x = np.array([1, 2, 2, 3, 3, 3, 4, 5, 5, 6.0])
    y = np.array([1, 1, 2, 2, 3, 5, 4, 4, 6, 6.0])
    assert kendall_tau_b(x, y) == pytest.approx(kendalltau(x, y, variant="b").statistic)
    assert np.isnan(kendall_tau_b(np.ones(5), np.arange(5.0)))


def test_stratified_bins():
    r0, r1 = np.array([0.5, 0.5, 0.9]), np.array([0.485, 0.3, 0.1])
    s0, s1 = np.array([1.0, 0.0, 1.0]), np.array([0.0, 1.0, 0.0])
    bins = stratified_accuracy(s0, s1, r0, r1, bins=(0.01, 0.1, 0.5, 1.0))
    assert [b["pairs"] for b in bins] == [1, 1, 1]
    assert [b["accuracy"] for b in bins] == [1.0, 0.0, 1.0]


def _synthetic_preferences(temperature: float, n: int = 20000, seed: int = 0):
    rng = np.random.default_rng(seed)
    ds = rng.normal(0, 3, n)
    y = (rng.random(n) < 1 / (1 + np.exp(-ds / temperature))).astype(float)
    return ds, y


def test_temperature_fit_recovers_known_temperature():
    ds, y = _synthetic_preferences(2.5)
    assert fit_temperature(ds, y) == pytest.approx(2.5, rel=0.10)


def test_ece_near_zero_when_calibrated_and_large_when_overconfident():
    ds, y = _synthetic_preferences(1.0)
    calibrated = 1 / (1 + np.exp(-ds))
    overconfident = 1 / (1 + np.exp(-ds * 5))
    ece_ok, table = expected_calibration_error(calibrated, y)
    ece_bad, _ = expected_calibration_error(overconfident, y)
    assert ece_ok < 0.02 and ece_bad > 0.08
    assert len(table) == 15 and sum(t["count"] for t in table) == len(y)


def test_isotonic_is_monotone_and_round_trips():
    ds, y = _synthetic_preferences(1.5)
    cal = Calibrator.fit(ds, y)
    grid = np.linspace(-15, 15, 400)
    p = cal.probability(grid)
    assert np.all(np.diff(p) >= 0) and p[0] >= 0 and p[-1] <= 1
    again = Calibrator.from_dict(cal.to_dict())
    np.testing.assert_array_equal(again.probability(grid), p)
    assert again.probability(np.array([0.0]), "temperature")[0] == pytest.approx(0.5)
    with pytest.raises(ValueError, match="unknown calibration method"):
        cal.probability(grid, "platt")


def test_value_order_correlation_and_overrating():
    from rewarding_dino_gym.evaluation.metrics import overrating, value_order_correlation

    t = np.arange(10)
    assert value_order_correlation(t ** 2.0, t) == pytest.approx(1.0)  # any increasing score: VOC 1
    assert value_order_correlation(-t.astype(float), t) == pytest.approx(-1.0)
    assert np.isnan(value_order_correlation(np.ones(10), t))
    reward = np.linspace(0, 1, 20)
    subset = np.zeros(20, bool)
    subset[:5] = True  # the five lowest-reward states
    assert overrating(reward, reward, subset) == pytest.approx(0.0)  # the right order: no overrating
    scores = reward.copy()
    scores[:5] += 2.0  # the model puts them above everything else
    assert overrating(scores, reward, subset) == pytest.approx(np.mean((np.arange(15, 20) - np.arange(5)) / 19))
    assert overrating(-reward, reward, ~subset) < 0
