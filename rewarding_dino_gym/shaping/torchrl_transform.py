"""TorchRL: potential-based shaping as a ``torchrl.envs.Transform`` (optional extra ``[torchrl]``).

:class:`PBRSTransform` adds ``base + scale * (gamma * phi(s') - phi(s))`` inside ``env.step``: its ``_step`` sees
the step's tensordict (``rdino_potential``: phi(s), carried from the previous step or the reset) and the next one
(the reached state's rendered views), and ``_reset`` starts the potential. The views come from each sub-env
(:class:`~.shaping.pbrs.RenderViews` with ``info_layout="torchrl"``, the gymnasium wrapper every batched path uses
to render the model's cameras into ``info``, here read by TorchRL's info dict reader), so a
``SerialEnv``/``ParallelEnv`` batch is scored in **one** encoder pass per step, and the rule is the one every other
wrapper applies (:func:`~.shaping.pbrs`). The next tensordict gets the shaped ``reward``,
the env's own reward as ``original_reward``, ``rdino_potential`` and ``rdino_shaping``.

Every key is declared where TorchRL expects it, so the env passes ``torchrl.envs.utils.check_env_specs`` and a
``torchrl.collectors.Collector`` (which preallocates its batch from the specs) can fill it:
``original_reward`` and ``rdino_shaping`` are per-step rewards in the reward spec (like ``reward``, they live
only under ``"next"`` and ``step_mdp`` never carries them to the root). So ``env.reward_keys`` lists three keys:
``env.reward_key`` raises, name ``"reward"`` where one key is needed, and a bare ``RewardSum()`` sums all three.
``rdino_potential`` is phi of the current state: an observation, set by ``reset`` and by every step, and carried to
the root by ``step_mdp``, which is where the next step reads phi(s) from. The check also compares observations with
the env's declared bounds: Meta-World envs from :func:`~.tasks.factory.make_task_env` declare their goal dims' true
bounds (:class:`~.tasks.factory.MetaWorldGoalBounds`; Meta-World's own 0..0 failed the check).

``ViewsInInfo``, this module's own render-into-info wrapper before, is a deprecated alias (kept for one release)
of ``RenderViews(env, spec, info_layout="torchrl")``.

Example:
    >>> from rewarding_dino_gym import PBRSTransform
    >>> from rewarding_dino_gym.hub.load import load_head
    >>> from rewarding_dino_gym.make import make_sparse
    >>> model = load_head("rdino-surrogate-v2-s16d4-64m02-24task")  # a shipped head (rdino heads list)
    >>> env = PBRSTransform.from_env_fns([lambda: make_sparse("drawer-open-v3")] * 2, model, "open the drawer")
    >>> rollout = env.rollout(3)
    >>> rollout["next", "reward"].shape, rollout["next", "original_reward"].shape
    (torch.Size([2, 3, 1]), torch.Size([2, 3, 1]))
    >>> env.close()
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from functools import partial
from typing import Any

import gymnasium as gym
import torch
from tensordict import TensorDictBase
from torchrl.data import Composite, Unbounded
from torchrl.envs import GymWrapper, ParallelEnv, SerialEnv, Transform, TransformedEnv
from torchrl.envs.gym_like import default_info_dict_reader

from rewarding_dino_gym._deprecated import warn_deprecated
from rewarding_dino_gym.common.defaults import DEFAULT_BASE_REWARD, DEFAULT_GAMMA, DEFAULT_SCALE
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.shaping.pbrs import ModelPotential, RenderViews, check_gamma, pbrs

FRAMES, SUCCESS = RenderViews.TORCHRL_FRAMES_KEY, RenderViews.TORCHRL_SUCCESS_KEY  # "rdino_frames", "rdino_success"
POTENTIAL, SHAPING, ORIGINAL = "rdino_potential", "rdino_shaping", "original_reward"


class ViewsInInfo(RenderViews):
    """Deprecated (kept for one release): ``RenderViews(env, spec, info_layout="torchrl")``, which it is; making one
    warns (``DeprecationWarning``), naming ``RenderViews``. A subclass, not a function: ``isinstance`` still works.

    Args:
        env: a MuJoCo env with the spec's cameras.
        spec: what to render.

    Warns:
        DeprecationWarning: always (use ``RenderViews(env, spec, info_layout="torchrl")``).
    """

    def __init__(self, env: gym.Env, spec: RenderSpec) -> None:
        warn_deprecated("rewarding_dino_gym.shaping.torchrl_transform.ViewsInInfo",
                        'rewarding_dino_gym.RenderViews(env, spec, info_layout="torchrl")')
        super().__init__(env, spec, info_layout="torchrl")


class PBRSTransform(Transform):
    """Shaping with a learned potential inside a TorchRL env's ``step``, batched over a batched env.

    Args:
        model: the ``RewardModel``.
        prompt: the goal text.
        gamma: the learner's discount (default :data:`~rewarding_dino_gym.common.defaults.DEFAULT_GAMMA`).
        scale: multiplies the shaping term (default :data:`~rewarding_dino_gym.common.defaults.DEFAULT_SCALE`).
        base_reward: ``"success"`` (the env's success flag, ``rdino_success``) or ``"env"`` (its own reward); no
            callable here.

    Raises:
        ValueError: ``base_reward`` is neither, or ``gamma`` is not in (0, 1].

    Warns:
        OutsideTrainingWarning: ``prompt`` is not one of the model's training prompts.

    Example:
        >>> from functools import partial
        >>> from torchrl.envs import SerialEnv, TransformedEnv
        >>> from rewarding_dino_gym import PBRSTransform
        >>> from rewarding_dino_gym.hub.load import load_head
        >>> from rewarding_dino_gym.make import make_sparse
        >>> from rewarding_dino_gym.shaping.torchrl_transform import make_torchrl_env
        >>> model = load_head("rdino-surrogate-v2-s16d4-64m02-24task")
        >>> make_env = partial(make_torchrl_env, lambda: make_sparse("drawer-open-v3"), model.config.render.nominal())
        >>> env = TransformedEnv(SerialEnv(2, make_env), PBRSTransform(model, "open the drawer"))
        >>> env.rollout(2)["next", "rdino_potential"].shape
        torch.Size([2, 2, 1])
        >>> env.close()
    """

    @classmethod
    def from_env_fns(cls, env_fns: Sequence[Callable[[], gym.Env]], model: Any, prompt: str,
                     batch: str = "serial", gamma: float = DEFAULT_GAMMA, scale: float = DEFAULT_SCALE,
                     base_reward: str = DEFAULT_BASE_REWARD) -> TransformedEnv:
        """A ``SerialEnv`` (``batch="serial"``) or ``ParallelEnv`` of your own ``env_fns``, each made a TorchRL env
        that renders the model's views into its info (:func:`make_torchrl_env`), shaped by this transform.

        Args:
            env_fns: one function per sub-env, each making a gymnasium MuJoCo env with the model's cameras.
            model: the ``RewardModel``.
            prompt: the goal text.
            batch: ``"serial"`` (``SerialEnv``, this process) or ``"parallel"`` (``ParallelEnv``, worker
                processes).
            gamma: the learner's discount.
            scale: multiplies the shaping term.
            base_reward: ``"success"`` or ``"env"``.

        Returns:
            The shaped ``TransformedEnv``.

        Raises:
            ValueError: an unknown ``batch``, or as the constructor.
        """
        if batch not in ("serial", "parallel"):
            raise ValueError(f"batch must be 'serial' or 'parallel', got {batch!r}")
        spec = model.config.render.nominal()
        fns = [partial(make_torchrl_env, f, spec) for f in env_fns]
        base = (SerialEnv if batch == "serial" else ParallelEnv)(len(fns), fns)
        return TransformedEnv(base, cls(model, prompt, gamma, scale, base_reward))

    def __init__(self, model: Any, prompt: str, gamma: float = DEFAULT_GAMMA, scale: float = DEFAULT_SCALE,
                 base_reward: str = DEFAULT_BASE_REWARD) -> None:
        super().__init__(in_keys=[], out_keys=[POTENTIAL, SHAPING, ORIGINAL])
        if base_reward not in ("success", "env"):
            raise ValueError(f"base_reward must be 'success' or 'env' here, got {base_reward!r}")
        self.potential = ModelPotential(model, prompt)
        self.gamma, self.scale, self.base_reward = check_gamma(gamma), float(scale), base_reward

    def _phi(self, frames: torch.Tensor) -> torch.Tensor:
        """phi of a batch of states' views ``(..., V, H, W, 3)``: one encoder pass for all of them."""
        flat = frames.reshape(-1, *frames.shape[-4:]).cpu().numpy()
        phi = self.potential.from_frames([list(f) for f in flat])
        return torch.as_tensor(phi, dtype=torch.float32).reshape(*frames.shape[:-4], 1)

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        phi = self._phi(tensordict_reset.get(FRAMES))
        reset = tensordict.get("_reset", None) if tensordict is not None else None
        old = tensordict.get(POTENTIAL, None) if tensordict is not None else None
        if reset is not None and old is not None:  # a partial reset keeps the running sub-envs' potentials
            phi = torch.where(reset.reshape(phi.shape), phi, old)
        tensordict_reset.set(POTENTIAL, phi)
        return tensordict_reset

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        reward = next_tensordict.get("reward")
        terminated = next_tensordict.get("terminated")
        base = next_tensordict.get(SUCCESS).reshape(reward.shape) if self.base_reward == "success" else reward
        phi_next = self._phi(next_tensordict.get(FRAMES))
        shaped, shaping, phi_next = pbrs(tensordict.get(POTENTIAL).numpy(), phi_next.numpy(), terminated.numpy(),
                                         base.numpy(), self.gamma, self.scale)
        next_tensordict.set(ORIGINAL, reward.clone())
        next_tensordict.set("reward", torch.as_tensor(shaped, dtype=reward.dtype))
        next_tensordict.set(SHAPING, torch.as_tensor(shaping, dtype=torch.float32))
        next_tensordict.set(POTENTIAL, torch.as_tensor(phi_next, dtype=torch.float32))
        return next_tensordict

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        """The env's observation spec with ``rdino_potential`` (float32 ``(..., 1)``) declared.

        Args:
            observation_spec: the base env's.

        Returns:
            The same spec, extended.
        """
        # phi(s) is part of the state the next step shapes from: an observation, so step_mdp carries it to the root
        observation_spec[POTENTIAL] = Unbounded((*observation_spec.shape, 1), dtype=torch.float32,
                                                device=observation_spec.device)
        return observation_spec

    def transform_reward_spec(self, reward_spec: Composite) -> Composite:
        """The env's reward spec with ``original_reward`` (the env's reward's spec) and ``rdino_shaping`` declared.

        Args:
            reward_spec: the base env's.

        Returns:
            The same spec, extended.

        Raises:
            KeyError: the env declares no ``"reward"``.
        """
        # Per-step rewards, not observations: declared as observations, step_mdp copied them to the root, where a
        # reset tensordict has none, so rollouts and the Collector's preallocated batch could not be stacked
        if "reward" not in reward_spec.keys():
            raise KeyError(f"PBRSTransform shapes the env's 'reward', but its reward spec has only "
                           f"{list(reward_spec.keys(True, True))}")
        reward = reward_spec["reward"]
        reward_spec[ORIGINAL] = reward.clone()  # the env's own reward: its spec, whatever its dtype
        reward_spec[SHAPING] = Unbounded(reward.shape, dtype=torch.float32, device=reward.device)
        return reward_spec


def make_torchrl_env(env_fn: Callable[[], gym.Env], spec: RenderSpec) -> GymWrapper:
    """One TorchRL ``GymWrapper`` of ``env_fn()`` whose info carries the rendered views and the success flag.

    Args:
        env_fn: makes the gymnasium MuJoCo env.
        spec: the views to render (a model's ``config.render.nominal()``).

    Returns:
        The TorchRL env, its info read into ``rdino_frames`` (uint8 ``(V, H, W, 3)``) and ``rdino_success``.
    """
    env = RenderViews(env_fn(), spec, info_layout="torchrl")
    wrapped = GymWrapper(env)
    views = (len(spec.cameras), spec.height, spec.width, 3)
    specs = {FRAMES: Unbounded(views, dtype=torch.uint8), SUCCESS: Unbounded((), dtype=torch.float32)}
    wrapped.set_info_dict_reader(default_info_dict_reader([FRAMES, SUCCESS], spec=specs))
    return wrapped
