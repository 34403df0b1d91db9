"""Pair sampling for RankNet training: supervision sources behind one interface, and the batch sampler.

Every source answers one question: *within a task, which pairs of frames are strictly ordered, and how?* It
returns pairs already oriented (first element preferred), so all sources feed the same loss with y = +1:

* :class:`AnalyticRewardSource` (default): normalised analytic rewards, pairs with |dr| >= min_delta (0.01);
  optionally with a fixed share of each task's frames drawn from its saved-policy episodes (``policy_share``);
* :class:`SparseSuccessSource`: success frames preferred over non-success frames;
* :class:`DemoOrderSource`: a later frame of an expert trajectory preferred over an earlier one (by default only
  up to the first success, after which the collection's expert hands over to a random policy);
* :class:`PreferenceFileSource`: explicit labelled pairs from a CSV file.

The :class:`PairSampler` draws, per pair, a task, two frames of it from the source, one prompt of the task's
*training* prompts (held-out paraphrases are never used), and one camera configuration (the gripper camera plus
one second view drawn from the alternatives), shared by both frames of the pair.
"""

from __future__ import annotations

import csv
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import numpy as np

from rewarding_dino_gym.collect.dataset import POLICY_KINDS
from rewarding_dino_gym.common.defaults import DEFAULT_MIN_DELTA
from rewarding_dino_gym.tasks.catalogue import task_info
from rewarding_dino_gym.tasks.spec import TaskSpec

#: The dataset index's ``policy`` value of saved-policy episodes (``rdino collect --policies``).
POLICY_KIND = POLICY_KINDS.index("policy")


class PairSource(Protocol):
    name: str

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` oriented pairs (better, worse) of dataset rows drawn from ``rows`` (one task's rows)."""
        ...

    def has_pairs(self, rows: np.ndarray) -> bool: ...


def _rejection_pairs(rows: np.ndarray, n: int, rng: np.random.Generator, value: np.ndarray,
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


def check_policy_share(share: float | None) -> None:
    """The one check of a ``policy_share`` setting (the train config's and the source's)."""
    if share is not None and not 0.0 < share < 1.0:
        raise ValueError(f"policy_share must be in (0, 1), got {share}; None draws every frame uniformly")


def policy_share_weights(kinds: np.ndarray, share: float) -> np.ndarray | None:
    """Draw probabilities over one task's rows that give its saved-policy rows (kind 2) ``share`` of the
    draws and the other rows the rest, uniformly within each group; None (uniform) when the task has no
    policy rows or only policy rows."""
    is_policy = kinds == POLICY_KIND
    n_policy = int(is_policy.sum())
    if n_policy in (0, len(kinds)):
        return None
    return np.where(is_policy, share / n_policy, (1.0 - share) / (len(kinds) - n_policy))


@dataclass
class AnalyticRewardSource:
    """Pairs ordered by normalised analytic reward, |dr| >= ``min_delta``.

    With ``policy`` (each dataset row's policy kind) and ``policy_share``, every frame of a pair comes from the
    task's saved-policy episodes with probability ``policy_share`` (where the task has them), so adding policy
    episodes neither drowns the random and expert frames nor is drowned by them."""

    reward_norm: np.ndarray
    min_delta: float = DEFAULT_MIN_DELTA
    policy: np.ndarray | None = None
    policy_share: float | None = None
    name: str = "analytic"

    def __post_init__(self) -> None:
        check_policy_share(self.policy_share)
        if self.policy_share is not None and self.policy is None:
            raise ValueError("policy_share needs policy: each row's policy kind (the dataset index's column)")

    def has_pairs(self, rows: np.ndarray) -> bool:
        v = self.reward_norm[rows]
        return len(rows) > 1 and float(v.max() - v.min()) >= self.min_delta

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        p = (None if self.policy_share is None else policy_share_weights(self.policy[rows], self.policy_share))
        return _rejection_pairs(rows, n, rng, self.reward_norm, self.min_delta, p)


@dataclass
class SparseSuccessSource:
    success: np.ndarray
    name: str = "sparse"

    def has_pairs(self, rows: np.ndarray) -> bool:
        s = self.success[rows]
        return bool(s.any() and (~s).any())

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        pos, neg = rows[self.success[rows]], rows[~self.success[rows]]
        return pos[rng.integers(0, len(pos), n)], neg[rng.integers(0, len(neg), n)]


class DemoOrderSource:
    """Later frames of an expert trajectory are preferred; optionally only up to its first success."""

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
        return bool(self._by_traj(rows))

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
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
    -1: b preferred; 0 rows are ties and skipped). Shard numbers are positions in the dataset's shard list."""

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
        return len(self._mine(rows)) > 0

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        mine = self._mine(rows)
        k = mine[rng.integers(0, len(mine), n)]
        return self.better[k], self.worse[k]


@dataclass
class PairBatch:
    better: np.ndarray  # dataset rows, preferred
    worse: np.ndarray  # dataset rows
    task: np.ndarray  # task index per pair
    prompt: np.ndarray  # index into the sampler's prompt list (global over tasks)
    second_view: np.ndarray  # index into the sampler's second-view camera list


class PairSampler:
    """Draws batches of pairs: same task, same prompt, same camera configuration within every pair.

    Tasks are drawn uniformly, so small tasks are not drowned by large ones.
    """

    def __init__(self, source: PairSource, task_of_row: np.ndarray, task_rows: dict[int, np.ndarray],
                 task_prompts: dict[int, list[int]], second_views: list[str]) -> None:
        empty = [t for t, r in task_rows.items() if not source.has_pairs(r)]
        if empty:
            raise ValueError(f"the {source.name!r} supervision gives no strictly ordered pairs for task index(es) "
                             f"{empty}: drop those tasks or collect more varied data")
        if not second_views:
            raise ValueError("no second view to sample: the cache needs a camera besides the gripper camera")
        self.source, self.task_of_row = source, task_of_row
        self.task_rows, self.task_prompts, self.second_views = task_rows, task_prompts, second_views
        self.tasks = sorted(task_rows)

    def sample(self, n: int, rng: np.random.Generator) -> PairBatch:
        tasks = np.asarray(self.tasks)[rng.integers(0, len(self.tasks), n)]
        better, worse = np.empty(n, np.int64), np.empty(n, np.int64)
        prompt = np.empty(n, np.int64)
        for t in np.unique(tasks):
            sel = np.flatnonzero(tasks == t)
            better[sel], worse[sel] = self.source.sample(self.task_rows[int(t)], len(sel), rng)
            options = self.task_prompts[int(t)]
            prompt[sel] = np.asarray(options)[rng.integers(0, len(options), len(sel))]
        second = rng.integers(0, len(self.second_views), n)
        return PairBatch(better, worse, tasks, prompt, second)


def split_trajectories(traj: np.ndarray, task: np.ndarray, policy: np.ndarray, fraction: float,
                       seed: int) -> np.ndarray:
    """Boolean per-row mask of validation rows: ~fraction of each task's trajectories, per policy kind."""
    rng = np.random.default_rng([seed, 7])
    val_traj: set[int] = set()
    for t in np.unique(task):
        for p in np.unique(policy[task == t]):
            trajs = np.unique(traj[(task == t) & (policy == p)])
            k = int(round(fraction * len(trajs)))
            if len(trajs) >= 2:
                val_traj.update(rng.choice(trajs, max(k, 1), replace=False).tolist())
    return np.isin(traj, list(val_traj))


def concat_batches(parts: list[PairBatch]) -> PairBatch:
    if len(parts) == 1:
        return parts[0]
    return PairBatch(*(np.concatenate([getattr(b, f) for b in parts]) for f in PairBatch.__dataclass_fields__))


def task_prompts(tasks: Sequence[str | TaskSpec]) -> tuple[list[tuple[str, str]], dict[int, list[int]]]:
    """The goal table a :class:`PairSampler` draws from: ``(task, prompt)`` rows over the tasks' *training*
    prompts (held-out paraphrases stay unseen), and each task index's row numbers (tasks: names or specs)."""
    prompts: list[tuple[str, str]] = []
    per_task: dict[int, list[int]] = {}
    for ti, task in enumerate(tasks):
        per_task[ti] = []
        spec = task_info(task)
        for p in spec.prompts:
            per_task[ti].append(len(prompts))
            prompts.append((spec.name, p))
    return prompts, per_task
