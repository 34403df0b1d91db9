"""On-policy diagnostics of a shaping potential during RL: is the potential right on the states the agent visits?

:class:`ShapingDiagnostics` is an SB3 callback. Over every rollout it collects the potential each shaping wrapper
(single-env or vectorised) wrote into ``info["rdino/potential"]`` and, when the env has an analytic reward, the
env's own reward kept in ``info["original_env_rew"]``. At the rollout's end it logs to SB3's logger (TensorBoard,
CSV, stdout, whatever the run configured) and appends one row to its own CSV:

* ``rdino/phi_mean``, ``rdino/phi_std``: the learned potential's level and spread over the rollout's states;
* ``rdino/phi_spearman``: Spearman correlation between the potential and the analytic reward **within an episode**,
  averaged over the episodes that ended in the rollout (``episodes`` of them; NaN when none did). Per episode,
  because sub-envs and episodes have different goals: pooled over them, a potential that ranks every episode's
  states right can still correlate poorly, and one that only tells layouts apart can correlate well;
* ``rdino/phi_spearman_pooled``: the same over all the rollout's states pooled;
* ``rdino/shaping_mean``, ``rdino/success_rate``, ``rdino/env_reward_mean``.

When shaping does not help, a low ``phi_spearman`` says the potential is wrong on the visited states; a high one
with a small ``phi_std`` says the scale is too small to matter next to the success reward.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy.stats import spearmanr
from stable_baselines3.common.callbacks import BaseCallback

from rewarding_dino_gym.shaping.pbrs import NS

FIELDS = ("steps", "states", "phi_mean", "phi_std", "phi_spearman", "shaping_mean", "env_reward_mean",
          "success_rate", "episodes", "phi_spearman_pooled")


def rollout_statistics(potentials: np.ndarray, env_rewards: np.ndarray, shaping: np.ndarray,
                       success: np.ndarray) -> dict[str, float]:
    """The diagnostics of one rollout's states.

    Args:
        potentials: phi of each state.
        env_rewards: the env's analytic reward of each state (NaN where it has none; may be all NaN).
        shaping: the shaping term of each step.
        success: 1 where the step succeeded, else 0.

    Returns:
        ``states``, ``phi_mean``, ``phi_std``, ``phi_spearman`` (pooled), ``shaping_mean``, ``env_reward_mean``,
        ``success_rate`` (NaN where there is nothing to average).

    Raises:
        ValueError: the arrays differ in length.

    Example:
        >>> import numpy as np
        >>> stats = rollout_statistics(np.array([0.1, 0.2, 0.4]), np.array([1.0, 2.0, 5.0]), np.zeros(3),
        ...                            np.array([0, 0, 1]))
        >>> stats["phi_spearman"], round(stats["success_rate"], 3)
        (1.0, 0.333)
    """
    n = len(potentials)
    if not (len(env_rewards) == len(shaping) == len(success) == n):
        raise ValueError(f"arrays of unequal length: {n}, {len(env_rewards)}, {len(shaping)}, {len(success)}")
    rho = spearman(potentials, env_rewards)
    return {"states": float(n), "phi_mean": float(potentials.mean()) if n else math.nan,
            "phi_std": float(potentials.std()) if n else math.nan, "phi_spearman": rho,
            "shaping_mean": float(shaping.mean()) if n else math.nan,
            "env_reward_mean": float(np.nanmean(env_rewards)) if np.isfinite(env_rewards).any() else math.nan,
            "success_rate": float(success.mean()) if n else math.nan}


def spearman(potentials: np.ndarray, env_rewards: np.ndarray) -> float:
    """Spearman's rho over the states with a finite analytic reward.

    Args:
        potentials: phi of each state.
        env_rewards: the analytic reward of each state (NaN: none).

    Returns:
        Spearman's rho; NaN with fewer than 3 finite rewards, or when either side is constant.
    """
    finite = np.isfinite(env_rewards)
    if finite.sum() > 2 and np.ptp(potentials[finite]) > 0 and np.ptp(env_rewards[finite]) > 0:
        return float(spearmanr(potentials[finite], env_rewards[finite]).statistic)
    return math.nan


class ShapingDiagnostics(BaseCallback):
    """Logs the shaping potential's on-policy statistics per rollout (TensorBoard via SB3's logger, and a CSV).

    Args:
        csv_path: rows are appended (a resumed run continues the file); ``None``: SB3's logger only.
        analytic_key: info key of the env's analytic reward (``original_env_rew``, kept by every rdino wrapper).
        verbose: SB3's callback verbosity.

    States that ended an episode by termination are skipped (their potential is 0 by the PBRS convention, not
    a score of the state). ``history`` holds every rollout's statistics (one dict per rollout, the CSV's columns).

    Example:
        >>> import tempfile
        >>> from pathlib import Path
        >>> import gymnasium as gym
        >>> from gymnasium.vector import AutoresetMode
        >>> from stable_baselines3 import PPO
        >>> from rewarding_dino_gym import SB3VecEnv, ShapingDiagnostics
        >>> envs = gym.make_vec("RewardingDINO/window-close-v3", num_envs=2, potential="analytic",
        ...                     autoreset_mode=AutoresetMode.SAME_STEP)
        >>> csv_path = Path(tempfile.mkdtemp()) / "diagnostics.csv"
        >>> callback = ShapingDiagnostics(csv_path)
        >>> _ = PPO("MlpPolicy", SB3VecEnv(envs), n_steps=16, batch_size=32, seed=0).learn(32, callback=callback)
        >>> callback.history[-1]["states"], read_diagnostics(csv_path)["steps"].tolist()
        (32.0, [32.0])
        >>> envs.close()
    """

    def __init__(self, csv_path: str | Path | None = None, analytic_key: str = "original_env_rew",
                 verbose: int = 0) -> None:
        super().__init__(verbose)
        self.csv_path = Path(csv_path) if csv_path is not None else None
        self.analytic_key = analytic_key
        self._rows: list[tuple[float, float, float, int]] = []
        self._episode: dict[int, list[tuple[float, float]]] = {}  # sub-env -> its running episode's (phi, r)
        self._episode_rhos: list[float] = []  # episodes that ended in this rollout
        self.history: list[dict[str, float]] = []

    def _on_step(self) -> bool:
        infos: list[dict[str, Any]] = self.locals.get("infos", [])
        dones = self.locals.get("dones", np.zeros(len(infos), bool))
        for i, (info, done) in enumerate(zip(infos, dones)):
            if f"{NS}/potential" not in info:
                continue
            if not done or info.get("TimeLimit.truncated", False):
                phi, analytic = float(info[f"{NS}/potential"]), float(info.get(self.analytic_key, math.nan))
                self._rows.append((phi, analytic, info.get(f"{NS}/shaping", math.nan),
                                   int(bool(info.get("success", False)))))
                self._episode.setdefault(i, []).append((phi, analytic))
            if done:
                states = np.asarray(self._episode.pop(i, []), np.float64).reshape(-1, 2)
                self._episode_rhos.append(spearman(states[:, 0], states[:, 1]))
        return True

    def _on_rollout_end(self) -> None:
        if not self._rows:
            return
        phi, analytic, shaping, success = (np.asarray(c, np.float64) for c in zip(*self._rows))
        self._rows = []
        stats = {"steps": float(self.num_timesteps), **rollout_statistics(phi, analytic, shaping, success)}
        rhos = np.asarray(self._episode_rhos, np.float64)
        self._episode_rhos = []
        stats["phi_spearman_pooled"] = stats["phi_spearman"]
        stats["episodes"] = float(len(rhos))
        stats["phi_spearman"] = float(np.nanmean(rhos)) if np.isfinite(rhos).any() else math.nan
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
            w.writerow({k: (int(v) if k in ("steps", "states", "episodes") else f"{v:.6g}")
                        for k, v in stats.items()})


def read_diagnostics(path: str | Path) -> dict[str, np.ndarray]:
    """A diagnostics CSV (:class:`ShapingDiagnostics`'s) as columns of floats.

    Args:
        path: the CSV.

    Returns:
        Column name -> one float per rollout, for the columns it has (older files lack the per-episode ones and
        their ``phi_spearman`` is the pooled one).

    Raises:
        ValueError: the file has no rows.
    """
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    if not rows:
        raise ValueError(f"{path} has no diagnostics rows")
    return {k: np.array([float(r[k]) for r in rows]) for k in FIELDS if k in rows[0]}
