"""Supervision other than the analytic reward, as pair sources of :mod:`rewarding_dino_gym.training.pairs`: success
frames over non-success ones (:class:`SparseSuccessSource`), a demonstration's later frames over its earlier ones
(:class:`DemoOrderSource`), and labelled pairs from a CSV file (:class:`PreferenceFileSource`)."""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np


@dataclass
class SparseSuccessSource:
    """Pairs of a success frame (preferred) and a non-success frame of the same task.

    Attributes:
        success: each dataset row's success flag (bool).
        name: ``"sparse"``.
    """

    success: np.ndarray
    name: str = "sparse"

    def has_pairs(self, rows: np.ndarray) -> bool:
        """Whether the rows hold both a success and a non-success frame.

        Args:
            rows: dataset rows of one task.

        Returns:
            True when at least one strictly ordered pair exists among them.
        """
        s = self.success[rows]
        return bool(s.any() and (~s).any())

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` (success, non-success) pairs of the rows, each side drawn uniformly.

        Args:
            rows: dataset rows of one task.
            n: how many pairs.
            rng: draws them.

        Returns:
            ``(better, worse)``, ``(n,)`` dataset rows each, the first preferred.
        """
        pos, neg = rows[self.success[rows]], rows[~self.success[rows]]
        return pos[rng.integers(0, len(pos), n)], neg[rng.integers(0, len(neg), n)]


class DemoOrderSource:
    """Later frames of an expert trajectory are preferred; optionally only up to its first success.

    Args:
        traj: each dataset row's trajectory id.
        step: each row's step within its trajectory.
        policy: each row's policy kind (1: expert; only those rows are used).
        success: each row's success flag.
        until_success: use an expert trajectory's frames only up to its first success (after it, collection
            hands over to a random policy).
    """

    name = "demo"

    def __init__(self, traj: np.ndarray, step: np.ndarray, policy: np.ndarray, success: np.ndarray,
                 until_success: bool = True) -> None:
        self.traj, self.step = traj, step
        usable = policy == 1
        if until_success:
            first = {}
            for r in np.flatnonzero(usable & success):
                first.setdefault(int(traj[r]), int(step[r]))
            usable &= np.array([step[r] <= first.get(int(traj[r]), np.iinfo(np.int64).max)
                                for r in range(len(traj))], bool)
        self.usable = usable

    def _by_traj(self, rows: np.ndarray) -> list[np.ndarray]:
        rows = rows[self.usable[rows]]
        return [g for t in np.unique(self.traj[rows]) if len(g := rows[self.traj[rows] == t]) > 1]

    def has_pairs(self, rows: np.ndarray) -> bool:
        """Whether an expert trajectory among the rows has two usable frames.

        Args:
            rows: dataset rows of one task.

        Returns:
            True when at least one strictly ordered pair exists among them.
        """
        return bool(self._by_traj(rows))

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` pairs of two frames of one expert trajectory, the later first.

        Args:
            rows: dataset rows of one task.
            n: how many pairs.
            rng: draws them.

        Returns:
            ``(better, worse)``, ``(n,)`` dataset rows each, the first preferred.
        """
        groups = self._by_traj(rows)
        pick = rng.integers(0, len(groups), n)
        better, worse = np.empty(n, np.int64), np.empty(n, np.int64)
        for k in range(n):
            g = groups[pick[k]]
            a, b = rng.choice(len(g), 2, replace=False)
            i, j = g[a], g[b]
            later = self.step[i] > self.step[j]
            better[k], worse[k] = (i, j) if later else (j, i)
        return better, worse


class PreferenceFileSource:
    """Labelled pairs from a CSV with columns ``a_shard,a_frame,b_shard,b_frame,label`` (label 1: a preferred,
    -1: b preferred; 0 rows are ties and skipped). Shard numbers are positions in the dataset's shard list.

    Args:
        path: the CSV.
        shard: each dataset row's shard number.
        frame: each row's frame within its shard.

    Raises:
        ValueError: a row names an unknown frame, lacks a column, or has a label other than 1, -1, 0.
    """

    name = "preferences"

    def __init__(self, path: str | Path, shard: np.ndarray, frame: np.ndarray) -> None:
        lookup = {(int(s), int(f)): r for r, (s, f) in enumerate(zip(shard, frame))}
        better, worse = [], []
        with open(path, newline="") as fh:
            for line_no, rec in enumerate(csv.DictReader(fh), start=2):
                try:
                    a = lookup[int(rec["a_shard"]), int(rec["a_frame"])]
                    b = lookup[int(rec["b_shard"]), int(rec["b_frame"])]
                    label = int(rec["label"])
                except KeyError as e:
                    raise ValueError(f"{path}:{line_no}: unknown frame or missing column {e}; columns are "
                                     "a_shard,a_frame,b_shard,b_frame,label") from e
                if label not in (-1, 0, 1):
                    raise ValueError(f"{path}:{line_no}: label must be 1, -1 or 0, got {label}")
                if label:
                    better.append(a if label > 0 else b)
                    worse.append(b if label > 0 else a)
        self.better, self.worse = np.array(better, np.int64), np.array(worse, np.int64)

    def _mine(self, rows: np.ndarray) -> np.ndarray:
        return np.flatnonzero(np.isin(self.better, rows) & np.isin(self.worse, rows))

    def has_pairs(self, rows: np.ndarray) -> bool:
        """Whether a labelled pair has both frames among the rows.

        Args:
            rows: dataset rows of one task.

        Returns:
            True when at least one strictly ordered pair exists among them.
        """
        return len(self._mine(rows)) > 0

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` of the labelled pairs within the rows, drawn with replacement.

        Args:
            rows: dataset rows of one task.
            n: how many pairs.
            rng: draws them.

        Returns:
            ``(better, worse)``, ``(n,)`` dataset rows each, the first preferred.
        """
        mine = self._mine(rows)
        k = mine[rng.integers(0, len(mine), n)]
        return self.better[k], self.worse[k]
