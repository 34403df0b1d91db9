"""On-policy diagnostics of a shaping potential during RL: is the potential right on the states the agent visits?

:class:`ShapingDiagnostics` is an SB3 callback. Over every rollout it collects the potential each shaping wrapper
(single-env or vectorised) wrote into ``info["rdino/potential"]`` and, when the env has an analytic reward, the
env's own reward kept in ``info["original_env_rew"]``. At the rollout's end it logs to SB3's logger (TensorBoard,
CSV, stdout, whatever the run configured) and appends one row to its own CSV:

* ``rdino/phi_mean``, ``rdino/phi_std``: the learned potential's level and spread over the rollout's states;
* ``rdino/phi_spearman``: Spearman correlation between the potential and the analytic reward over those states;
* ``rdino/shaping_mean``, ``rdino/success_rate``, ``rdino/env_reward_mean``.

When shaping does not help, a low ``phi_spearman`` says the potential is wrong on the visited states; a high one
with a small ``phi_std`` says the scale is too small to matter next to the success reward.

Example:
    >>> from stable_baselines3 import PPO  # doctest: +SKIP
    >>> PPO("MlpPolicy", venv).learn(100_000, callback=ShapingDiagnostics("runs/diag.csv"))  # doctest: +SKIP
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from .shaping import NS

FIELDS = ("steps", "states", "phi_mean", "phi_std", "phi_spearman", "shaping_mean", "env_reward_mean",
          "success_rate")


def rollout_statistics(potentials: np.ndarray, env_rewards: np.ndarray, shaping: np.ndarray,
                       success: np.ndarray) -> dict[str, float]:
    """The diagnostics of one rollout's states (1-d arrays of equal length; ``env_rewards`` may be all NaN)."""
    from scipy.stats import spearmanr

    n = len(potentials)
    if not (len(env_rewards) == len(shaping) == len(success) == n):
        raise ValueError(f"arrays of unequal length: {n}, {len(env_rewards)}, {len(shaping)}, {len(success)}")
    finite = np.isfinite(env_rewards)
    rho = math.nan
    if finite.sum() > 2 and np.ptp(potentials[finite]) > 0 and np.ptp(env_rewards[finite]) > 0:
        rho = float(spearmanr(potentials[finite], env_rewards[finite]).statistic)
    return {"states": float(n), "phi_mean": float(potentials.mean()) if n else math.nan,
            "phi_std": float(potentials.std()) if n else math.nan, "phi_spearman": rho,
            "shaping_mean": float(shaping.mean()) if n else math.nan,
            "env_reward_mean": float(np.nanmean(env_rewards)) if finite.any() else math.nan,
            "success_rate": float(success.mean()) if n else math.nan}


class ShapingDiagnostics(BaseCallback):
    """Logs the shaping potential's on-policy statistics per rollout (TensorBoard via SB3's logger, and a CSV).

    Args:
        csv_path: rows are appended (a resumed run continues the file); ``None``: SB3's logger only.
        analytic_key: info key of the env's analytic reward (``original_env_rew``, kept by every rdino wrapper).

    States that ended an episode by termination are skipped (their potential is 0 by the PBRS convention, not
    a score of the state).

    Example:
        >>> callback = ShapingDiagnostics("runs/ppo/diagnostics.csv")
        >>> PPO("MlpPolicy", shaped_venv).learn(100_000, callback=callback)  # doctest: +SKIP
        >>> callback.history[-1]["phi_spearman"]  # doctest: +SKIP
        0.61
    """

    def __init__(self, csv_path: str | Path | None = None, analytic_key: str = "original_env_rew",
                 verbose: int = 0) -> None:
        super().__init__(verbose)
        self.csv_path = Path(csv_path) if csv_path is not None else None
        self.analytic_key = analytic_key
        self._rows: list[tuple[float, float, float, int]] = []
        self.history: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        infos: list[dict[str, Any]] = self.locals.get("infos", [])
        dones = self.locals.get("dones", np.zeros(len(infos), bool))
        for info, done in zip(infos, dones):
            if f"{NS}/potential" not in info:
                continue
            if done and not info.get("TimeLimit.truncated", False):
                continue
            self._rows.append((info[f"{NS}/potential"], float(info.get(self.analytic_key, math.nan)),
                               info.get(f"{NS}/shaping", math.nan), int(bool(info.get("success", False)))))
        return True

    def _on_rollout_end(self) -> None:
        if not self._rows:
            return
        phi, analytic, shaping, success = (np.asarray(c, np.float64) for c in zip(*self._rows))
        self._rows = []
        stats = {"steps": float(self.num_timesteps), **rollout_statistics(phi, analytic, shaping, success)}
        self.history.append(stats)
        for key, value in stats.items():
            if key != "steps":
                self.logger.record(f"{NS}/{key}", value)
        if self.csv_path is not None:
            self._append(stats)

    def _append(self, stats: dict[str, float]) -> None:
        self.csv_path.parent.mkdir(parents=True, exist_ok=True)
        new = not self.csv_path.exists() or self.csv_path.stat().st_size == 0
        with open(self.csv_path, "a", newline="") as f:  # appended per rollout: a crash keeps every finished row
            w = csv.DictWriter(f, fieldnames=list(FIELDS))
            if new:
                w.writeheader()
            w.writerow({k: (int(v) if k in ("steps", "states") else f"{v:.6g}") for k, v in stats.items()})


def read_diagnostics(path: str | Path) -> dict[str, np.ndarray]:
    """A diagnostics CSV as columns of floats."""
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} has no diagnostics rows")
    return {k: np.array([float(r[k]) for r in rows]) for k in FIELDS}
