"""Rendering a model's views into ``info``, for the batched shaping paths (gymnasium vector envs, SB3,
TorchRL), which encode every sub-env's frames in one pass outside the sub-envs."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
from rewarding_dino_gym.rendering.spec import RenderSpec

NS = "rdino"  # info keys live under this namespace: rdino/potential, rdino/shaping, ...


FRAMES_KEY = f"{NS}/frames"


def no_frames_error(where: str, envs: list[int] | None = None) -> RuntimeError:
    """The one error every vector wrapper raises when a sub-env's info carries no rendered frames.

    Args:
        where: which info lacked them (``"reset"``, ``"step"``, ``"final"``).
        envs: the sub-envs whose frames are missing; None: all of them.

    Returns:
        The error, to raise.
    """
    who = "the sub-envs" if envs is None else f"sub-env(s) {envs}"
    return RuntimeError(f"no rendered frames in the {where} info of {who}: wrap each sub-env in "
                        "RenderViews(env, model.config.render.nominal()) (make_shaped_vec does)")


class RenderViews(gym.Wrapper):
    """Puts the views of the state after every ``reset``/``step`` into the info: the one render-into-info wrapper
    of every batched shaping path (gymnasium vector envs, SB3, TorchRL).

    ``info_layout`` picks how:

    * ``"gymnasium"`` (default): ``info["rdino/frames"]``, a list of the views (uint8 ``(H, W, 3)`` each), read by
      the gymnasium-vector and SB3 wrappers;
    * ``"torchrl"``: ``info["rdino_frames"]``, the views stacked (uint8 ``(V, H, W, 3)``), and
      ``info["rdino_success"]``, the env's success flag as a float32 scalar, for TorchRL's info dict reader
      (:func:`~.shaping.torchrl_transform.make_torchrl_env`). That reader reads every value's ``.dtype``, so it
      takes neither a list nor Meta-World's Python float ``success``. (A ``"/"`` key would work there: the
      underscored names are the ones TorchRL users' tensordicts have always had.)

    Args:
        env: a MuJoCo env with the spec's cameras.
        spec: what to render (a model's ``config.render.nominal()``, as it was trained on).
        info_layout: ``"gymnasium"`` or ``"torchrl"`` (above).

    Raises:
        ValueError: an unknown ``info_layout``, or a camera of the spec the env does not have.
        TypeError: ``env`` is not a MuJoCo env.

    Example:
        >>> from rewarding_dino_gym import RenderSpec
        >>> from rewarding_dino_gym.make import make_sparse
        >>> env = RenderViews(make_sparse("drawer-open-v3"), RenderSpec(width=32, height=32))
        >>> obs, info = env.reset(seed=0)
        >>> [f.shape for f in info["rdino/frames"]]  # gripperPOV, corner
        [(32, 32, 3), (32, 32, 3)]
        >>> env.close()
    """

    INFO_LAYOUTS = ("gymnasium", "torchrl")
    TORCHRL_FRAMES_KEY, TORCHRL_SUCCESS_KEY = f"{NS}_frames", f"{NS}_success"

    def __init__(self, env: gym.Env, spec: RenderSpec, info_layout: str = "gymnasium") -> None:
        if info_layout not in self.INFO_LAYOUTS:
            raise ValueError(f"info_layout must be one of {self.INFO_LAYOUTS}, got {info_layout!r}: 'gymnasium' for "
                             "the gymnasium-vector and SB3 wrappers, 'torchrl' for TorchRL's GymWrapper")
        super().__init__(env)
        self.renderer = MultiViewRenderer(spec)
        self.renderer.check_cameras(env)
        self.info_layout = info_layout
        self.frames_key = FRAMES_KEY if info_layout == "gymnasium" else self.TORCHRL_FRAMES_KEY
        self._reset_info: dict | None = None

    def _add_views(self, info: dict) -> dict:
        views = self.renderer.render(self.env)
        if self.info_layout == "gymnasium":
            info[FRAMES_KEY] = views
        else:
            info[self.TORCHRL_FRAMES_KEY] = np.stack(views)
            info[self.TORCHRL_SUCCESS_KEY] = np.float32(info.get("success", 0.0))
        return info

    def reset(self, **kwargs: Any) -> tuple[Any, dict]:
        """Reset the env and render its first state into the info.

        Args:
            **kwargs: passed to the env's ``reset`` (``seed``, ``options``).

        Returns:
            The env's ``(obs, info)``, ``info`` with the views (``info_layout``).
        """
        obs, info = self.env.reset(**kwargs)
        self._reset_info = self._add_views(info)
        return obs, info

    def step(self, action: Any) -> tuple[Any, float, bool, bool, dict]:
        """Step the env and render the state it reached into the info (a terminal one too).

        Args:
            action: the env's action.

        Returns:
            The env's ``(obs, reward, terminated, truncated, info)``, ``info`` with the views.
        """
        # SB3's SubprocVecEnv worker re-sends the last reset info with every step: drop its frames once they have
        # travelled, so each frame crosses the pipe once.
        if self._reset_info is not None:
            self._reset_info.pop(self.frames_key, None)
            self._reset_info = None
        obs, reward, terminated, truncated, info = self.env.step(action)
        return obs, reward, terminated, truncated, self._add_views(info)
