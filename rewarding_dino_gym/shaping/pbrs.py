"""Potential-based reward shaping (Ng et al. 1999) with a learned image reward as the potential.

``PBRSRewardWrapper`` returns ``base + scale * (gamma * phi(s') - phi(s))``. The base reward is Meta-World's
binary success by default (as in the paper). With phi a function of state this keeps the optimal policy; a
learned phi sees only images, a partial observation, so the guarantee holds only as far as the cameras show
the task-relevant state (docs/concepts/pbrs.md).

Potentials:

* :class:`ModelPotential`: a ``RewardModel`` and a prompt. Renders the model's cameras exactly as its training
  data was rendered (its ``RenderSpec``, jitter off), one encoder pass per step; the tokens of the current
  frame are kept, so a prompt change costs one head pass and no encoder pass. Raw scores have an arbitrary
  scale: they are mapped to ~[0, 1] with the 5th/95th score percentiles stored at training time.
* :class:`AnalyticPotential`: the env's analytic dense reward normalised to [0, 1] (Meta-World: / 10; an oracle).
* any callable ``phi(env, obs, info) -> float``.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from gymnasium.core import ActType, ObsType

# The one set of shaping defaults (gamma, scale, base reward) lives in .defaults; re-exported here.
from rewarding_dino_gym.common.defaults import DEFAULT_BASE_REWARD, DEFAULT_GAMMA, DEFAULT_SCALE, BaseReward  # noqa: F401
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer, mujoco_handles
from rewarding_dino_gym.rendering.spec import RenderSpec

NS = "rdino"  # info keys live under this namespace: rdino/potential, rdino/shaping, ...


class OutsideTrainingWarning(UserWarning):
    """A learned potential is used on a task or prompt its head was not trained on."""


_WARNED: set[tuple[str, str]] = set()


def warn_outside_training(model: Any, task: str | None = None, prompt: str | None = None,
                          note: str | None = None) -> bool:
    """Warn once per (model, task or prompt) when a model potential is used outside its training tasks/prompts.

    A head trained on a few tasks gives untrained noise elsewhere, silently; this says so, naming its tasks.
    ``note``: a sentence appended to the warning (the registered ids say whether any shipped head covers the task).
    Returns whether it warned.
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
    """phi(s) from a RewardModel: normalised score of the rendered views under the current prompt."""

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
        if not isinstance(prompt, str) or not prompt.strip():
            raise ValueError(f"prompt must be a non-empty string, got {prompt!r}")
        warn_outside_training(self.model, prompt=prompt)
        self.prompt = prompt
        self._goal = self.model.goal_embedding(prompt)

    def check_env(self, env: gym.Env) -> None:
        mujoco_handles(env)
        self.renderer.check_cameras(env)

    def frames(self, env: gym.Env) -> list[np.ndarray]:
        return self.renderer.render(env)

    def from_frames(self, frames: list[list[np.ndarray]]) -> np.ndarray:
        """phi for several states' frames in one encoder pass; caches the tokens of every state given."""
        return self.score(self.encode(frames))

    def encode(self, frames: list[list[np.ndarray]]) -> torch.Tensor:
        """Tokens ``(N, V, T, D)`` of N states' frames (each a list of the spec's views), one encoder pass."""
        return self.model.encode_views([np.stack([f[v] for f in frames]) for v in range(len(self.spec.cameras))])

    def score(self, tokens: torch.Tensor) -> np.ndarray:
        """phi ``(N,)`` of tokens from :meth:`encode` (one head pass); caches them for :meth:`rescore_cached`."""
        self._tokens = tokens
        return self._head(tokens)

    def _head(self, tokens: Any) -> np.ndarray:
        with torch.inference_mode():
            s = self.model.head(tokens, self._goal).float().cpu().numpy()
        return (s - self.offset) / self.span

    def rescore_cached(self) -> np.ndarray:
        """phi of the last scored state(s) under the current prompt: a head pass, no encoder pass."""
        if self._tokens is None:
            raise RuntimeError("no cached frame to rescore; call reset() first")
        return self._head(self._tokens)

    def __call__(self, env: gym.Env, obs: Any, info: dict) -> float:
        return float(self.from_frames([self.frames(env)])[0])


class AnalyticPotential:
    """The env's analytic dense reward of the current state, divided by ``reward_max``.

    Works on any env with Meta-World's ``evaluate_state(obs, action) -> (reward, info)`` (Meta-World's and the
    pick-cube env). ``reward_max`` None: the env's ``reward_max`` attribute if it has one (pick-cube: 1), else
    Meta-World's 10. Evaluated with a zero action: Meta-World's step reward also depends on the action taken, and
    a potential must be a function of the state alone.
    """

    METAWORLD_REWARD_MAX = 10.0

    def __init__(self, reward_max: float | None = None) -> None:
        self.reward_max = reward_max

    def __call__(self, env: gym.Env, obs: Any, info: dict) -> float:
        base = env.unwrapped
        if not hasattr(base, "evaluate_state"):
            raise TypeError(f"{type(base).__name__} has no evaluate_state(obs, action): the analytic potential "
                            "needs a Meta-World or pick-cube env; pass a callable potential for other envs")
        reward, _ = base.evaluate_state(obs, np.zeros(env.action_space.shape, np.float32))
        scale = self.reward_max or float(getattr(base, "reward_max", self.METAWORLD_REWARD_MAX))
        return float(reward) / scale


def check_gamma(gamma: float) -> float:
    """The learner's discount, validated: shaping is potential-based only with the learner's own gamma."""
    if not 0.0 < float(gamma) <= 1.0:
        raise ValueError(f"gamma must be in (0, 1] (the learner's discount, SB3 PPO: {DEFAULT_GAMMA}), got {gamma}")
    return float(gamma)


def check_finite(phi: Any, where: str) -> np.ndarray:
    """Potentials as float64, refusing NaN/inf: a broken model or callable must not reach the learner as a reward."""
    arr = np.asarray(phi, dtype=np.float64)
    bad = np.flatnonzero(~np.isfinite(arr.reshape(-1)))
    if len(bad):
        raise ValueError(f"the potential is not finite ({arr.reshape(-1)[bad].tolist()}) at {where}"
                         f"{'' if arr.ndim == 0 else f' for sub-env(s) {bad.tolist()}'}; the reward model or "
                         "potential callable returned it: check its inputs, or the model with rdino evaluate")
    return arr


def pbrs(phi: Any, phi_next: Any, terminated: Any, base: Any, gamma: float,
         scale: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The one shaping rule every wrapper applies (scalars or one value per sub-env): ``(reward, shaping, phi')``.

    ``reward = base + scale * (gamma * phi' - phi)`` with ``phi' = 0`` at a true terminal state: a terminal state
    has no future, or the agent could be paid for ending episodes. On truncation the episode is cut, not finished:
    the learner bootstraps from s', so ``phi(s')`` stays real.
    """
    phi_next = np.where(np.asarray(terminated, bool), 0.0, check_finite(phi_next, "s'"))
    shaping = float(scale) * (float(gamma) * phi_next - check_finite(phi, "s"))
    return np.asarray(base, np.float64) + shaping, shaping, phi_next


def record_shaping(info: dict, env_reward: float, potential: float, shaping: float, base: float,
                   prompt: str | None) -> None:
    """The info keys every shaping wrapper adds (single-env and vectorised alike)."""
    info["original_env_rew"] = float(env_reward)
    info[f"{NS}/potential"] = float(potential)
    info[f"{NS}/shaping"] = float(shaping)
    info[f"{NS}/base_reward"] = float(base)
    info[f"{NS}/prompt"] = prompt


def base_reward_value(kind: BaseReward, obs: Any, env_reward: float, info: dict) -> float:
    if callable(kind):
        return float(kind(obs, env_reward, info))
    if kind == "success":
        if "success" not in info:
            raise KeyError("base_reward='success' needs info['success'] (Meta-World sets it); pass "
                           "base_reward='env' or a callable for other envs")
        return float(info["success"])
    if kind == "env":
        return float(env_reward)
    raise ValueError(f"unknown base_reward {kind!r}; use 'success', 'env' or a callable (obs, reward, info)")


class Shared:
    """A constructor argument recorded by reference in ``env.spec`` (a reward model, a potential object).

    gymnasium deep-copies a wrapper's recorded arguments into every ``env.spec`` and, on ``env.spec.make()``,
    compares them with the remade env's: a deep-copied model is another object, never equal, so remaking failed,
    and copying a model per spec is waste. ``Shared`` copies as itself and compares by identity of what it holds.
    """

    def __init__(self, obj: Any) -> None:
        self.obj = obj

    def __deepcopy__(self, memo: dict) -> Shared:
        return self

    def __eq__(self, other: object) -> bool:
        return isinstance(other, Shared) and other.obj is self.obj

    def __hash__(self) -> int:
        return id(self.obj)

    def __repr__(self) -> str:
        return f"Shared({type(self.obj).__name__})"


class PBRSRewardWrapper(gym.Wrapper[ObsType, ActType, ObsType, ActType], gym.utils.RecordConstructorArgs):
    """Shape an env's reward with a potential: ``base + scale * (gamma * phi(s') - phi(s))``.

    Args:
        env: a MuJoCo gymnasium env (for ``ModelPotential``) or any env (callable potential).
        potential: a ``RewardModel`` (with ``prompt``), ``"analytic"``, a potential object or a callable
            ``phi(env, obs, info) -> float``.
        prompt: goal text for a model potential; change it with ``set_prompt`` or ``prompt_schedule``.
        gamma: the learner's discount (SB3 PPO: 0.99). Shaping is only potential-based with the same gamma.
        scale: multiplies the shaping term (default :data:`DEFAULT_SCALE`, 10: the measured scale at which PPO
            solved window-close-v3; both potentials are ~[0, 1] and the base success reward is 1).
        base_reward: ``"success"`` (default, Meta-World's binary success), ``"env"`` or ``f(obs, r, info)``.
        prompt_schedule: ``f(step, info) -> prompt`` called after every step; chains reward functions.

    ``info`` keeps the env's reward under ``original_env_rew`` and ``success``, and adds ``rdino/potential``,
    ``rdino/shaping``, ``rdino/base_reward`` and ``rdino/prompt``.

    Example:
        >>> import gymnasium as gym, numpy as np
        >>> env = gym.make("CartPole-v1")
        >>> env = PBRSRewardWrapper(env, potential=lambda e, obs, info: -abs(float(obs[2])), base_reward="env")
        >>> obs, info = env.reset(seed=0)
        >>> obs, reward, terminated, truncated, info = env.step(0)
        >>> sorted(k for k in info if k.startswith("rdino/"))
        ['rdino/base_reward', 'rdino/potential', 'rdino/prompt', 'rdino/shaping']
    """

    def __init__(self, env: gym.Env, potential: Any = None, prompt: str | None = None, gamma: float = DEFAULT_GAMMA,
                 scale: float = DEFAULT_SCALE, base_reward: BaseReward = DEFAULT_BASE_REWARD,
                 prompt_schedule: Callable[[int, dict], str] | None = None) -> None:
        potential = potential.obj if isinstance(potential, Shared) else potential
        gym.utils.RecordConstructorArgs.__init__(self, potential=Shared(potential), prompt=prompt, gamma=gamma,
                                                 scale=scale, base_reward=base_reward, prompt_schedule=prompt_schedule)
        gym.Wrapper.__init__(self, env)
        self.gamma = check_gamma(gamma)
        self.potential = make_potential(potential, prompt)
        if isinstance(self.potential, ModelPotential):
            self.potential.check_env(env)
        self.scale, self.base_reward = float(scale), base_reward
        self.prompt_schedule = prompt_schedule
        self._phi: float | None = None
        self._t = 0

    @property
    def prompt(self) -> str | None:
        return getattr(self.potential, "prompt", None)

    def set_prompt(self, prompt: str) -> None:
        """Switch goals mid-episode; phi(s) is recomputed under the new prompt from the cached frame."""
        if not isinstance(self.potential, ModelPotential):
            raise TypeError("only a RewardModel potential takes prompts")
        if prompt != self.potential.prompt:
            self.potential.set_prompt(prompt)
            if self._phi is not None:
                self._phi = float(self.potential.rescore_cached()[0])

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[Any, dict]:
        obs, info = self.env.reset(seed=seed, options=options)
        self._t = 0
        self._phi = float(check_finite(self.potential(self.env, obs, info), "reset"))
        info[f"{NS}/potential"] = self._phi
        info[f"{NS}/prompt"] = self.prompt
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        if self._phi is None:
            raise RuntimeError("call reset() before step()")
        obs, env_reward, terminated, truncated, info = self.env.step(action)
        phi_next = 0.0 if terminated else self.potential(self.env, obs, info)  # not rendered when terminal
        base = base_reward_value(self.base_reward, obs, float(env_reward), info)
        reward, shaping, phi_next = (float(x) for x in pbrs(self._phi, phi_next, terminated, base, self.gamma,
                                                            self.scale))
        record_shaping(info, env_reward, phi_next, shaping, base, self.prompt)
        self._phi = phi_next
        self._t += 1
        if self.prompt_schedule is not None and not (terminated or truncated):
            self.set_prompt(self.prompt_schedule(self._t, info))
        return obs, reward, terminated, truncated, info


def make_potential(potential: Any, prompt: str | None) -> Any:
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


FRAMES_KEY = f"{NS}/frames"


def no_frames_error(where: str, envs: list[int] | None = None) -> RuntimeError:
    """The one error every vector wrapper raises when a sub-env's info carries no rendered frames."""
    who = "the sub-envs" if envs is None else f"sub-env(s) {envs}"
    return RuntimeError(f"no rendered frames in the {where} info of {who}: wrap each sub-env in "
                        "RenderViews(env, model.config.render.nominal()) (make_shaped_vec does)")


class RenderViews(gym.Wrapper):
    """Puts the views of the state after every ``reset``/``step`` into ``info["rdino/frames"]``.

    Example:
        >>> env = RenderViews(env, RenderSpec(cameras=("gripperPOV", "corner")))  # doctest: +SKIP
        >>> obs, info = env.reset()  # doctest: +SKIP
        >>> [f.shape for f in info["rdino/frames"]]  # doctest: +SKIP
        [(224, 224, 3), (224, 224, 3)]
    """

    def __init__(self, env: gym.Env, spec: RenderSpec) -> None:
        super().__init__(env)
        self.renderer = MultiViewRenderer(spec)
        self.renderer.check_cameras(env)
        self._reset_info: dict | None = None

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        obs, info = self.env.reset(**kwargs)
        info[FRAMES_KEY] = self.renderer.render(self.env)
        self._reset_info = info
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        # SB3's SubprocVecEnv worker re-sends the last reset info with every step: drop its frames once they have
        # travelled, so each frame crosses the pipe once.
        if self._reset_info is not None:
            self._reset_info.pop(FRAMES_KEY, None)
            self._reset_info = None
        obs, reward, terminated, truncated, info = self.env.step(action)
        info[FRAMES_KEY] = self.renderer.render(self.env)
        return obs, reward, terminated, truncated, info
