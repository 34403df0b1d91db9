"""How collection acts: a random policy that repeats its actions (the paper's collection hyperparameter), and a
scripted expert that hands over to it while the task is solved (the paper's switching). Each is called as
``policy(obs, info) -> (action, acting)``, ``acting`` saying who acted (1 expert, 0 random), which the dataset
records per step."""

from __future__ import annotations

from typing import Any

import numpy as np


class RandomRepeatPolicy:
    """A uniformly random action, repeated ``n`` times (the paper's collection hyperparameter).

    A naive random policy barely moves the arm; repeating an action for ``n`` steps covers more space. Called as
    ``policy(obs, info) -> (action, acting)``, ``acting`` 0 (random).

    Args:
        low: the action space's lower bounds.
        high: its upper bounds.
        n: the repeat.
        rng: draws the actions.

    Raises:
        ValueError: ``n < 1``.

    Example:
        >>> policy = RandomRepeatPolicy(np.full(2, -1.0), np.full(2, 1.0), 3, np.random.default_rng(0))
        >>> actions = [policy(None, {})[0] for _ in range(4)]
        >>> bool((actions[0] == actions[2]).all()), bool((actions[2] == actions[3]).all())
        (True, False)
    """

    kind = "random"

    def __init__(self, low: np.ndarray, high: np.ndarray, n: int, rng: np.random.Generator) -> None:
        if n < 1:
            raise ValueError(f"action repeat n must be >= 1, got {n}")
        self.low, self.high, self.n, self.rng = np.asarray(low), np.asarray(high), int(n), rng
        self._action: np.ndarray | None = None
        self._left = 0

    def reset(self) -> None:
        """Draw a new action at the next call (an episode starts)."""
        self._left = 0

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> tuple[np.ndarray, int]:
        if self._left == 0:
            self._action = self.rng.uniform(self.low, self.high).astype(np.float32)
            self._left = self.n
        self._left -= 1
        return self._action.copy(), 0


class ExpertSwitchPolicy:
    """Scripted expert that hands over to a random policy while the task is solved, and back when it is not.

    ``info["success"]`` of the last step decides who acts; called as ``policy(obs, info) -> (action, acting)``,
    ``acting`` says who did (1 expert, 0 random).

    Args:
        expert: any object with ``get_action(obs)`` (Meta-World's scripted policies, or a task spec's expert:
            :meth:`~rewarding_dino_gym.tasks.spec.TaskSpec.make_expert`).
        fallback: acts while the task is solved.
        low: the action space's lower bounds (the expert's actions are clipped to them).
        high: its upper bounds.
    """

    kind = "expert"

    def __init__(self, expert: Any, fallback: RandomRepeatPolicy, low: np.ndarray, high: np.ndarray) -> None:
        self.expert, self.fallback, self.low, self.high = expert, fallback, low, high

    def reset(self) -> None:
        """Reset the fallback (an episode starts)."""
        self.fallback.reset()

    def __call__(self, obs: np.ndarray, info: dict[str, Any]) -> tuple[np.ndarray, int]:
        if bool(info.get("success", False)):
            return self.fallback(obs, info)[0], 0
        self.fallback.reset()  # a fresh random action next time the task is solved
        return np.clip(self.expert.get_action(obs), self.low, self.high).astype(np.float32), 1
