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
    """Temperature T maximising the likelihood of P(y=1) = sigmoid(delta_s / T), y in {0, 1}.

    Args:
        delta_s: score differences s0 - s1 of pairs.
        y: 1 where state 0 is the preferred one, else 0.

    Returns:
        T, searched in [e^-10, e^10].
    """
    def nll(log_t: float) -> float:
        p = np.clip(_sigmoid(delta_s / np.exp(log_t)), 1e-12, 1 - 1e-12)
        return float(-np.mean(y * np.log(p) + (1 - y) * np.log(1 - p)))

    res = minimize_scalar(nll, bounds=(-10.0, 10.0), method="bounded")
    return float(np.exp(res.x))


@dataclass
class Calibrator:
    """Maps a score difference s0 - s1 to P(state 0 preferred over state 1).

    Attributes:
        temperature: T of sigmoid(ds / T).
        iso_x: the isotonic regression's thresholds (score differences, increasing).
        iso_y: its probabilities at them (non-decreasing, in [0, 1]).

    Example:
        >>> import numpy as np
        >>> ds = np.array([-2.0, -1.0, -0.5, 0.5, 1.0, 2.0])
        >>> cal = Calibrator.fit(ds, np.array([0, 0, 1, 0, 1, 1]))
        >>> cal.probability([-3.0, 3.0]).tolist(), Calibrator.from_dict(cal.to_dict()) == cal
        ([0.0, 1.0], True)
    """

    temperature: float
    iso_x: list[float]
    iso_y: list[float]

    @classmethod
    def fit(cls, delta_s: np.ndarray, y: np.ndarray) -> Calibrator:
        """Fit both maps on labelled pairs.

        Args:
            delta_s: score differences s0 - s1.
            y: 1 where state 0 is preferred, else 0.

        Returns:
            The calibrator.
        """
        iso = IsotonicRegression(y_min=0.0, y_max=1.0, out_of_bounds="clip", increasing=True).fit(delta_s, y)
        return cls(fit_temperature(delta_s, y), iso.X_thresholds_.tolist(), iso.y_thresholds_.tolist())

    def probability(self, delta_s: np.ndarray, method: str = "isotonic") -> np.ndarray:
        """P(state 0 preferred) of score differences.

        Args:
            delta_s: score differences s0 - s1.
            method: ``"isotonic"`` (interpolated, clipped at the ends) or ``"temperature"`` (the sigmoid).

        Returns:
            The probabilities, float64.

        Raises:
            ValueError: an unknown method.
        """
        delta_s = np.asarray(delta_s, np.float64)
        if method == "temperature":
            return _sigmoid(delta_s / self.temperature)
        if method == "isotonic":
            return np.interp(delta_s, self.iso_x, self.iso_y)
        raise ValueError(f"unknown calibration method {method!r}; use 'isotonic' or 'temperature'")

    def to_dict(self) -> dict:
        """As ``calibration.json`` stores it.

        Returns:
            ``{"temperature": T, "isotonic": {"x": [...], "y": [...]}}``.
        """
        return {"temperature": self.temperature, "isotonic": {"x": self.iso_x, "y": self.iso_y}}

    @classmethod
    def from_dict(cls, d: dict) -> Calibrator:
        """The calibrator of a :meth:`to_dict` dict.

        Args:
            d: the dict.

        Returns:
            The calibrator.
        """
        return cls(float(d["temperature"]), list(d["isotonic"]["x"]), list(d["isotonic"]["y"]))
