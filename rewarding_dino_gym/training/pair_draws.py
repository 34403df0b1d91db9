"""Drawing strictly ordered pairs by rejection: the one sampler the pair sources share."""

from __future__ import annotations

import numpy as np


def rejection_pairs(rows: np.ndarray, n: int, rng: np.random.Generator, value: np.ndarray,
                     min_delta: float, p: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Pairs of ``rows`` whose ``value`` differs by >= min_delta, oriented higher first; each frame drawn
    uniformly, or with probabilities ``p`` (one per row of ``rows``)."""
    def draw() -> np.ndarray:
        # the uniform path keeps its own RNG calls, so unweighted runs draw exactly the pairs they always did
        return rows[rng.integers(0, len(rows), 2 * n) if p is None else rng.choice(len(rows), 2 * n, p=p)]

    better, worse, have = [], [], 0
    for _ in range(1000):
        i, j = draw(), draw()
        d = value[i] - value[j]
        ok = np.abs(d) >= min_delta
        i, j, d = i[ok], j[ok], d[ok]
        better.append(np.where(d > 0, i, j))
        worse.append(np.where(d > 0, j, i))
        have += len(i)
        if have >= n:
            return np.concatenate(better)[:n], np.concatenate(worse)[:n]
    raise ValueError(f"could not draw {n} pairs with |d| >= {min_delta} from {len(rows)} rows")
