"""The potentials a shaping wrapper calls as ``phi(env, obs, info)``.

* :class:`ModelPotential`: a ``RewardModel`` and a prompt. Renders the model's cameras exactly as its training
  data was rendered (its ``RenderSpec``, jitter off), one encoder pass per step; the tokens of the current
  frame are kept, so a prompt change costs one head pass and no encoder pass. Raw scores have an arbitrary
  scale: they are mapped to ~[0, 1] with the 5th/95th score percentiles stored at training time.
* :class:`AnalyticPotential`: the env's analytic dense reward normalised to [0, 1] (Meta-World: / 10; an oracle).
* any callable ``phi(env, obs, info) -> float`` (:func:`make_potential` passes it through).
"""

from __future__ import annotations

import warnings
from typing import Any

import gymnasium as gym
import numpy as np
import torch

from rewarding_dino_gym.common.warning_types import OutsideTrainingWarning
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer, mujoco_handles

_WARNED: set[tuple[str, str]] = set()


def warn_outside_training(model: Any, task: str | None = None, prompt: str | None = None,
                          note: str | None = None) -> bool:
    """Warn once per (model, task or prompt) when a model potential is used outside its training tasks/prompts.

    A head trained on a few tasks gives untrained noise elsewhere, silently; this says so, naming its tasks.

    Args:
        model: the ``RewardModel`` (its ``config.training`` records the tasks and prompts it was trained on).
        task: the task it is about to shape; None: not checked.
        prompt: the goal text it is about to score; None: not checked. Checked only when ``task`` is None or
            one of its tasks; a paraphrase it was evaluated on (``held_out_prompts``) counts as known.
        note: a sentence appended to the warning (the registered ids say whether any shipped head covers the task).

    Returns:
        Whether it warned (False: inside its training, or already warned for this model and task/prompt).

    Warns:
        OutsideTrainingWarning: ``task`` is not one of the model's training tasks, or ``prompt`` not one of its
            prompts.
    """
    rec = model.config.training
    tasks = list(rec.tasks)
    key = str(model.config.encoder_fingerprint) + ":" + ",".join(tasks)
    known = {p for ps in rec.prompts.values() for p in ps} | {p for ps in rec.held_out_prompts.values() for p in ps}
    problem = None
    if task is not None and tasks and task not in tasks:
        problem, what = f"task {task!r}", task
    elif prompt is not None and known and prompt not in known:
        problem, what = f"prompt {prompt!r} (not one of its training prompts or their paraphrases)", prompt
    if problem is None or (key, what) in _WARNED:
        return False
    _WARNED.add((key, what))
    warnings.warn(f"the reward model was trained on tasks {tasks}, not on {problem}: its potential there is "
                  "untested and may be noise; train a head on this task (rdino collect/embed/train) or pass "
                  "potential='analytic' for an oracle" + (f". {note}" if note else ""), OutsideTrainingWarning,
                  stacklevel=3)
    return True


class ModelPotential:
    """phi(s) from a RewardModel: normalised score of the rendered views under the current prompt.

    Args:
        model: the ``RewardModel``; its cameras are rendered as its training data was (``config.render``,
            jitter off).
        prompt: the goal text.
        normalise: map the raw scores to ~[0, 1] with the 5th/95th score percentiles stored at training time
            (``config.training.score_percentiles``); False, or a model without them: the raw scores.

    Raises:
        ValueError: ``prompt`` is empty or not a string.
    """

    def __init__(self, model: Any, prompt: str, normalise: bool = True) -> None:
        self.model = model
        # Score exactly what the model was trained on; camera jitter was augmentation, so the nominal pose here.
        self.spec = model.config.render.nominal()
        self.renderer = MultiViewRenderer(self.spec)
        norm = model.config.training.score_percentiles if normalise else None
        self.offset, self.span = (float(norm[0]), float(norm[1] - norm[0]) or 1.0) if norm else (0.0, 1.0)
        self._goal = None
        self.prompt = ""
        self.set_prompt(prompt)
        self._tokens = None

    def set_prompt(self, prompt: str) -> None:
        """Score under another goal from now on (its text embedding is computed once here).

        Args:
            prompt: the new goal text.

        Raises:
            ValueError: ``prompt`` is empty or not a string.

        Warns:
            OutsideTrainingWarning: ``prompt`` is not one of the model's training prompts (once per prompt).
        """
        if not isinstance(prompt, str) or not prompt.strip():
            raise ValueError(f"prompt must be a non-empty string, got {prompt!r}")
        warn_outside_training(self.model, prompt=prompt)
        self.prompt = prompt
        self._goal = self.model.goal_embedding(prompt)

    def check_env(self, env: gym.Env) -> None:
        """Check, before the first step, that ``env`` can be rendered for this model.

        Args:
            env: the env to shape.

        Raises:
            TypeError: ``env`` is not a MuJoCo env (no ``unwrapped.model``/``unwrapped.data``).
            ValueError: the model's cameras are not the env's named cameras nor the spec's virtual ones.
        """
        mujoco_handles(env)
        self.renderer.check_cameras(env)

    def frames(self, env: gym.Env) -> list[np.ndarray]:
        """The model's views of ``env``'s current state.

        Args:
            env: a MuJoCo env.

        Returns:
            One uint8 ``(H, W, 3)`` frame per camera of the spec, in its order.
        """
        return self.renderer.render(env)

    def from_frames(self, frames: list[list[np.ndarray]]) -> np.ndarray:
        """phi for several states' frames in one encoder pass; caches the tokens of every state given.

        Args:
            frames: N states' views, each a list of the spec's views (uint8 ``(H, W, 3)``).

        Returns:
            phi of each state, ``(N,)``.
        """
        return self.score(self.encode(frames))

    def encode(self, frames: list[list[np.ndarray]]) -> torch.Tensor:
        """The encoder's tokens of N states' frames, one encoder pass.

        Args:
            frames: N states' views, each a list of the spec's views (uint8 ``(H, W, 3)``).

        Returns:
            Tokens ``(N, V, T, D)``: V views of T patch tokens of dimension D.
        """
        return self.model.encode_views([np.stack([f[v] for f in frames]) for v in range(len(self.spec.cameras))])

    def score(self, tokens: torch.Tensor) -> np.ndarray:
        """phi of tokens from :meth:`encode` (one head pass); caches them for :meth:`rescore_cached`.

        Args:
            tokens: ``(N, V, T, D)``, as :meth:`encode` returns them.

        Returns:
            phi of each state, ``(N,)``.
        """
        self._tokens = tokens
        return self._head(tokens)

    def _head(self, tokens: Any) -> np.ndarray:
        with torch.inference_mode():
            s = self.model.head(tokens, self._goal).float().cpu().numpy()
        return (s - self.offset) / self.span

    def rescore_cached(self) -> np.ndarray:
        """phi of the last scored state(s) under the current prompt: a head pass, no encoder pass.

        Returns:
            phi of each state last given to :meth:`score` (or :meth:`from_frames`), ``(N,)``.

        Raises:
            RuntimeError: nothing was scored yet.
        """
        if self._tokens is None:
            raise RuntimeError("no cached frame to rescore; call reset() first")
        return self._head(self._tokens)

    def __call__(self, env: gym.Env, obs: Any, info: dict) -> float:
        """phi of ``env``'s current state (rendered here; ``obs`` and ``info`` are not read)."""
        return float(self.from_frames([self.frames(env)])[0])


class AnalyticPotential:
    """The env's analytic dense reward of the current state, divided by ``reward_max``.

    Works on any env with Meta-World's ``evaluate_state(obs, action) -> (reward, info)`` (Meta-World's and the
    pick-cube env). ``reward_max`` None: the env's ``reward_max`` attribute if it has one (pick-cube: 1), else
    Meta-World's 10. Evaluated with a zero action: Meta-World's step reward also depends on the action taken, and
    a potential must be a function of the state alone.

    Args:
        reward_max: divides the env's dense reward; None: the env's ``reward_max``, else 10.
    """

    METAWORLD_REWARD_MAX = 10.0

    def __init__(self, reward_max: float | None = None) -> None:
        self.reward_max = reward_max

    def __call__(self, env: gym.Env, obs: Any, info: dict) -> float:
        """phi of the state ``obs``: ``env.unwrapped.evaluate_state(obs, 0) / reward_max``.

        Raises:
            TypeError: the env has no ``evaluate_state``.
        """
        base = env.unwrapped
        if not hasattr(base, "evaluate_state"):
            raise TypeError(f"{type(base).__name__} has no evaluate_state(obs, action): the analytic potential "
                            "needs a Meta-World or pick-cube env; pass a callable potential for other envs")
        reward, _ = base.evaluate_state(obs, np.zeros(env.action_space.shape, np.float32))
        scale = self.reward_max or float(getattr(base, "reward_max", self.METAWORLD_REWARD_MAX))
        return float(reward) / scale


def make_potential(potential: Any, prompt: str | None) -> Any:
    """The potential object a wrapper calls as ``phi(env, obs, info)``.

    Args:
        potential: a ``RewardModel`` (anything with ``score`` and ``encode_views``), ``"analytic"`` or a callable.
        prompt: the goal text, required with a ``RewardModel``.

    Returns:
        A :class:`ModelPotential`, an :class:`AnalyticPotential` or the callable itself.

    Raises:
        ValueError: no potential, an unknown string, or a model without a prompt.
        TypeError: ``potential`` is none of these.
    """
    if potential is None:
        raise ValueError("potential is required: a RewardModel (with prompt=...), 'analytic', or a callable")
    if isinstance(potential, str):
        if potential == "analytic":
            return AnalyticPotential()
        raise ValueError(f"unknown potential {potential!r}; use a RewardModel, 'analytic' or a callable")
    if hasattr(potential, "score") and hasattr(potential, "encode_views"):
        if prompt is None:
            raise ValueError("a RewardModel potential needs prompt=..., e.g. 'open the drawer'")
        return ModelPotential(potential, prompt)
    if callable(potential):
        return potential
    raise TypeError(f"potential must be a RewardModel, 'analytic' or a callable, got {type(potential).__name__}")
