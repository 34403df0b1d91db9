"""P(state 0 preferred over state 1) from a score difference: the calibration a :class:`RewardModel` carries.

Fitted by ``rdino evaluate`` (:mod:`rewarding_dino_gym.evaluation.evaluate`) and saved beside the head; it lives
with the model, which loads it, so that the model imports nothing from the evaluation stage.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from sklearn.isotonic import IsotonicRegression


def _sigmoid(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))  # overflow-free logistic


def fit_temperature(delta_s: np.ndarray, y: np.ndarray) -> float:
    """Temperature T maximising the likelihood of P(y=1) = sigmoid(delta_s / T), y in {0, 1}."""
    def nll(log_t: float) -> float:
        p = np.clip(_sigmoid(delta_s / np.exp(log_t)), 1e-12, 1 - 1e-12)
        return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))

    res = minimize_scalar(nll, bounds=(-10.0, 10.0), method="bounded")
    return float(np.exp(res.x))


@dataclass
class Calibrator:
    """Maps a score difference s0 - s1 to P(state 0 preferred over state 1).

    ``temperature``: sigmoid(ds / T). ``iso_x``/``iso_y``: isotonic regression as monotone interpolation points.
    """

    temperature: float
    iso_x: list[float]
    iso_y: list[float]

    @classmethod
    def fit(cls, delta_s: np.ndarray, y: np.ndarray) -> Calibrator:
        iso = IsotonicRegression(y_min=0.0, y_max=1.0, out_of_bounds="clip", increasing=True).fit(delta_s, y)
        return cls(fit_temperature(delta_s, y), iso.X_thresholds_.tolist(), iso.y_thresholds_.tolist())

    def probability(self, delta_s: np.ndarray, method: str = "isotonic") -> np.ndarray:
        delta_s = np.asarray(delta_s, np.float64)
        if method == "temperature":
            return _sigmoid(delta_s / self.temperature)
        if method == "isotonic":
            return np.interp(delta_s, self.iso_x, self.iso_y)
        raise ValueError(f"unknown calibration method {method!r}; use 'isotonic' or 'temperature'")

    def to_dict(self) -> dict:
        return {"temperature": self.temperature, "isotonic": {"x": self.iso_x, "y": self.iso_y}}

    @classmethod
    def from_dict(cls, d: dict) -> Calibrator:
        return cls(float(d["temperature"]), list(d["isotonic"]["x"]), list(d["isotonic"]["y"]))
