"""A scripted pick-cube expert: approach, descend, grasp, lift, carry, hold at the goal.

Like Meta-World's scripted policies it is a function of the observation alone (``get_action(obs)``), so the
collection's expert <-> random switching works unchanged: whatever state the random policy left, the expert
picks up from there (re-opening and re-approaching a dropped or missed cube).
"""

from __future__ import annotations

import numpy as np

from rewarding_dino_gym.tasks.pick_cube.scene import CUBE_HALF

HOVER = 0.07  # m above the cube centre before descending
XY_TOL = 0.008  # m: aligned above the cube
GRASP_TOL = 0.012  # m: the TCP at the grasp point
CLOSED_ON_CUBE = 2 * CUBE_HALF + 0.006  # finger opening below this: the fingers are on the cube (or past it)
CLOSED_EMPTY = 2 * CUBE_HALF - 0.01  # finger opening below this: closed on nothing


class PickCubeExpert:
    """``get_action(obs) -> action`` for :class:`~rewarding_dino_gym.tasks.pick_cube.env.PickCubeEnv` observations.

    Args:
        action_scale: the env's ``action_scale`` (metres per unit action): the TCP moves to its target in as
            few steps as the action bound allows.

    Example:
        >>> from rewarding_dino_gym.tasks.pick_cube import PickCubeEnv
        >>> env, expert = PickCubeEnv(), PickCubeExpert()
        >>> obs, info = env.reset(seed=0)
        >>> for _ in range(150):
        ...     obs, reward, terminated, truncated, info = env.step(expert.get_action(obs))
        >>> bool(info["success"])
        True
    """

    def __init__(self, action_scale: float = 0.015) -> None:
        self.action_scale = action_scale

    def get_action(self, obs: np.ndarray) -> np.ndarray:
        """The expert's action for a state, from the observation alone.

        Args:
            obs: a :class:`~rewarding_dino_gym.tasks.pick_cube.env.PickCubeEnv` observation (14,).

        Returns:
            The action (4,), float32: TCP displacement in [-1, 1] and the gripper command (-1 open, +1 closed).
        """
        obs = np.asarray(obs, dtype=np.float64)
        tcp, opening, cube, goal = obs[0:3], float(obs[3]), obs[4:7], obs[11:14]
        grasp_point = cube + np.array([0.0, 0.0, 0.004])
        d_xy = float(np.linalg.norm(tcp[:2] - cube[:2]))
        at_cube = float(np.linalg.norm(tcp - grasp_point)) < GRASP_TOL
        if at_cube and CLOSED_EMPTY <= opening < CLOSED_ON_CUBE:
            target, grip = goal, 1.0  # holding: carry to the goal and keep it there
        elif at_cube and opening >= CLOSED_ON_CUBE:
            target, grip = grasp_point, 1.0  # in place: close
        elif at_cube or (d_xy < XY_TOL and opening < CLOSED_EMPTY):
            target, grip = tcp + np.array([0.0, 0.0, 0.02]), -1.0  # closed on nothing: open while backing off
        elif d_xy < XY_TOL:
            target, grip = grasp_point, -1.0  # aligned: descend, open
        elif tcp[2] < cube[2] + HOVER - 0.02:
            target, grip = np.array([tcp[0], tcp[1], cube[2] + HOVER]), -1.0  # too low to travel: rise first
        else:
            target, grip = np.array([cube[0], cube[1], cube[2] + HOVER]), -1.0  # travel above the cube
        move = np.clip((target - tcp) / self.action_scale, -1.0, 1.0)
        return np.concatenate([move, [grip]]).astype(np.float32)
