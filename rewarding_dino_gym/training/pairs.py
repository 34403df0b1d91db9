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

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from rewarding_dino_gym.collect.dataset import POLICY_KINDS
from rewarding_dino_gym.common.defaults import DEFAULT_MIN_DELTA
from rewarding_dino_gym.tasks.catalogue import task_info
from rewarding_dino_gym.tasks.spec import TaskSpec
from rewarding_dino_gym.training.pair_draws import rejection_pairs
from rewarding_dino_gym.training.supervision import (  # noqa: F401  (re-exported: the sources behind one interface)
    DemoOrderSource,
    PreferenceFileSource,
    SparseSuccessSource,
)

#: The dataset index's ``policy`` value of saved-policy episodes (``rdino collect --policies``).
POLICY_KIND = POLICY_KINDS.index("policy")


class PairSource(Protocol):
    """What every supervision source provides: oriented pairs of one task's dataset rows.

    Attributes:
        name: the source's name (``--supervision``), for errors.
    """

    name: str

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` oriented pairs of dataset rows drawn from ``rows`` (one task's rows).

        Args:
            rows: dataset rows of one task.
            n: how many pairs.
            rng: draws them.

        Returns:
            ``(better, worse)``, ``(n,)`` dataset rows each, the first preferred.
        """
        ...

    def has_pairs(self, rows: np.ndarray) -> bool:
        """Whether ``rows`` hold any strictly ordered pair.

        Args:
            rows: dataset rows of one task.

        Returns:
            True when at least one strictly ordered pair exists among them.
        """
        ...


def check_policy_share(share: float | None) -> None:
    """The one check of a ``policy_share`` setting (the train config's and the source's).

    Args:
        share: the share of draws from saved-policy frames; None: uniform.

    Raises:
        ValueError: ``share`` is not in (0, 1).
    """
    if share is not None and not 0.0 < share < 1.0:
        raise ValueError(f"policy_share must be in (0, 1), got {share}; None draws every frame uniformly")


def policy_share_weights(kinds: np.ndarray, share: float) -> np.ndarray | None:
    """Draw probabilities over one task's rows that give its saved-policy rows (kind 2) ``share`` of the
    draws and the other rows the rest, uniformly within each group; None (uniform) when the task has no
    policy rows or only policy rows.

    Args:
        kinds: each row's policy kind (the dataset index's ``policy`` column).
        share: the saved-policy rows' share of the draws, in (0, 1).

    Returns:
        One probability per row (summing to 1), or None.

    Example:
        >>> policy_share_weights(np.array([0, 0, 2, 2]), 0.25).tolist()
        [0.375, 0.375, 0.125, 0.125]
    """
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
    episodes neither drowns the random and expert frames nor is drowned by them.

    Attributes:
        reward_norm: each dataset row's reward, normalised per task.
        min_delta: the smallest reward difference that orders a pair.
        policy: each row's policy kind; needed with ``policy_share``.
        policy_share: the saved-policy frames' share of the draws; None: uniform.
        name: ``"analytic"``.

    Raises:
        ValueError: ``policy_share`` outside (0, 1), or given without ``policy``.

    Example:
        >>> source = AnalyticRewardSource(np.array([0.0, 0.5, 1.0]))
        >>> better, worse = source.sample(np.arange(3), 4, np.random.default_rng(0))
        >>> bool((source.reward_norm[better] > source.reward_norm[worse]).all())
        True
    """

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
        """Whether two of the rows' rewards differ by at least ``min_delta``.

        Args:
            rows: dataset rows of one task.

        Returns:
            True when at least one strictly ordered pair exists among them.
        """
        v = self.reward_norm[rows]
        return len(rows) > 1 and float(v.max() - v.min()) >= self.min_delta

    def sample(self, rows: np.ndarray, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """``n`` pairs of the rows, the higher reward first (frames drawn by rejection).

        Args:
            rows: dataset rows of one task.
            n: how many pairs.
            rng: draws them.

        Returns:
            ``(better, worse)``, ``(n,)`` dataset rows each, the first preferred.

        Raises:
            ValueError: 1,000 rounds of draws found fewer than ``n`` ordered pairs.
        """
        p = (None if self.policy_share is None else policy_share_weights(self.policy[rows], self.policy_share))
        return rejection_pairs(rows, n, rng, self.reward_norm, self.min_delta, p)


@dataclass
class PairBatch:
    """One batch of pairs, as :meth:`PairSampler.sample` draws it (one entry per pair in each array).

    Attributes:
        better: dataset rows, preferred.
        worse: dataset rows.
        task: task index per pair.
        prompt: index into the sampler's prompt list (global over tasks).
        second_view: index into the sampler's second-view camera list.
    """

    better: np.ndarray  # dataset rows, preferred
    worse: np.ndarray  # dataset rows
    task: np.ndarray  # task index per pair
    prompt: np.ndarray  # index into the sampler's prompt list (global over tasks)
    second_view: np.ndarray  # index into the sampler's second-view camera list


class PairSampler:
    """Draws batches of pairs: same task, same prompt, same camera configuration within every pair.

    Tasks are drawn uniformly, so small tasks are not drowned by large ones.

    Args:
        source: the supervision.
        task_of_row: each dataset row's task index.
        task_rows: task index -> its dataset rows.
        task_prompts: task index -> its rows of the goal table (:func:`task_prompts`).
        second_views: the cameras a pair's second view is drawn from.

    Raises:
        ValueError: a task gives the source no ordered pair, or there is no second view.

    Example:
        >>> source = AnalyticRewardSource(np.array([0.0, 0.5, 1.0, 0.0, 1.0]))
        >>> sampler = PairSampler(source, np.array([0, 0, 0, 1, 1]), {0: np.arange(3), 1: np.arange(3, 5)},
        ...                       {0: [0, 1], 1: [2]}, ["corner", "corner2"])
        >>> batch = sampler.sample(8, np.random.default_rng(0))
        >>> batch.better.shape, bool((source.reward_norm[batch.better] > source.reward_norm[batch.worse]).all())
        ((8,), True)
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
        """A batch of ``n`` pairs: a task per pair, two of its frames, one of its prompts, one second view.

        Args:
            n: how many pairs.
            rng: draws everything.

        Returns:
            The batch.
        """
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
    """The validation rows: ~``fraction`` of each task's trajectories, per policy kind (at least one of each kind
    with two or more trajectories).

    Args:
        traj: each row's trajectory id.
        task: each row's task index.
        policy: each row's policy kind.
        fraction: the validation share of trajectories.
        seed: the split's seed.

    Returns:
        A boolean mask over the rows (True: validation).
    """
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
    """One batch of several (the ranks' or task groups' shares of a global batch).

    Args:
        parts: the batches, in order.

    Returns:
        Their pairs concatenated.
    """
    if len(parts) == 1:
        return parts[0]
    return PairBatch(*(np.concatenate([getattr(b, f) for b in parts]) for f in PairBatch.__dataclass_fields__))


def task_prompts(tasks: Sequence[str | TaskSpec]) -> tuple[list[tuple[str, str]], dict[int, list[int]]]:
    """The goal table a :class:`PairSampler` draws from: ``(task, prompt)`` rows over the tasks' *training*
    prompts (held-out paraphrases stay unseen), and each task index's row numbers.

    Args:
        tasks: the training tasks (names or specs), by task index.

    Returns:
        ``(table, per_task)``: the ``(task, prompt)`` rows, and task index -> its row numbers.

    Raises:
        ValueError: a task is neither in the catalogue nor registered.

    Example:
        >>> table, per_task = task_prompts(["drawer-open-v3"])
        >>> table[0], per_task[0][:2]
        (('drawer-open-v3', 'open the drawer'), [0, 1])
    """
    prompts: list[tuple[str, str]] = []
    per_task: dict[int, list[int]] = {}
    for ti, task in enumerate(tasks):
        per_task[ti] = []
        spec = task_info(task)
        for p in spec.prompts:
            per_task[ti].append(len(prompts))
            prompts.append((spec.name, p))
    return prompts, per_task
