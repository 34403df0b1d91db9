"""``PickCubeEnv``: pick up a cube and hold it at a goal, with a Franka arm under Cartesian delta control.

The paper's 25th training task (a replica of the authors' FR3 lab scene with a ManiSkill-inspired reward), built
on the Franka model of gymnasium-robotics (see :mod:`.scene`).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from rewarding_dino_gym.common.defaults import DEFAULT_IMAGE_SIZE
from rewarding_dino_gym.rendering.headless_gl import use_headless_gl
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.tasks.pick_cube.scene import CUBE_HALF, TABLE_TOP, TCP_IN_HAND, scene_xml

use_headless_gl()

import mujoco  # noqa: E402  (after use_headless_gl: MuJoCo reads MUJOCO_GL at import)

ARM_JOINTS = tuple(f"robot:panda0_joint{i}" for i in range(1, 8))
FINGER_JOINTS = ("robot:panda0_finger_joint1", "robot:panda0_finger_joint2")
# A Franka "ready" configuration; the weld pulls it to the exact home pose of the hand in __init__.
READY_QPOS = np.array([0.0, -0.3, 0.0, -2.2, 0.0, 0.5, 1.5])
HOME_TCP = np.array([0.45, 0.0, 0.30])
# Hand pointing down, fingers closing along world x (columns: the last link's x, y, z axes in the world); this
# keeps joint 7 mid-range at the home pose.
HAND_DOWN = np.array([[np.sqrt(0.5), np.sqrt(0.5), 0.0], [np.sqrt(0.5), -np.sqrt(0.5), 0.0], [0.0, 0.0, -1.0]]).T
HAND_FROM_TCP = -HAND_DOWN @ np.array([0.0, 0.0, TCP_IN_HAND])  # the welded link's origin relative to the TCP
TCP_LOW = np.array([0.2, -0.4, TABLE_TOP + 0.005])  # the TCP target's workspace box
TCP_HIGH = np.array([0.8, 0.4, 0.5])
CUBE_XY_LOW, CUBE_XY_HIGH = np.array([0.38, -0.15]), np.array([0.58, 0.15])
GOAL_LOW, GOAL_HIGH = np.array([0.35, -0.2, TABLE_TOP + CUBE_HALF + 0.03]), np.array([0.6, 0.2, 0.28])
SUCCESS_DIST = 0.025  # m, cube centre to goal
STILL_SPEED = 0.05  # m/s: the cube counts as still below this speed
REWARD_TERMS = 5.0  # reach + grasp + place + static (max 4), and 5 on success: normalised by 5


class PickCubeEnv(gym.Env[np.ndarray, np.ndarray]):
    """Pick up a red 4 cm cube from the table and hold it still at a goal (a green marker) in the air.

    Action (Box(-1, 1, (4,))): TCP displacement ``action[:3] * action_scale`` metres per step (a mocap weld, as in
    Meta-World) and a gripper command ``action[3]`` (-1 open ... +1 closed; finger position targets).
    Observation (Box, float32, 14): TCP position (3), finger opening (1, metres), cube position (3), cube
    quaternion (4, wxyz), goal position (3).
    Reward (a function of the state, in [0, 1]; ManiSkill's PickCube dense reward, normalised by 5):
    ``reach + grasped + grasped * place + placed * static``, 5 on success, all divided by 5, where
    ``reach = 1 - tanh(5 d(tcp, cube))``, ``place = 1 - tanh(5 d(cube, goal))``, ``static = 1 - tanh(5 |arm qvel|)``.
    ``info["success"]``: the cube within 2.5 cm of the goal and still (< 5 cm/s). Episodes end only by
    truncation (``max_episode_steps`` 500 when made through ``gym.make``, like Meta-World).
    Control runs at 30 Hz (20 physics steps of 1/600 s), the paper's pick-cube sample interval.

    Args:
        render_mode: ``"rgb_array"`` for :meth:`render`, or None.
        action_scale: metres of TCP displacement per unit action.
        frame_skip: physics steps per control step.
        width: :meth:`render`'s frame width in pixels.
        height: :meth:`render`'s frame height in pixels.
        camera_name: the camera :meth:`render` draws (the scene names ``gripperPOV``, ``corner`` ...
            ``corner4``, ``topview``).

    Raises:
        ValueError: an unsupported ``render_mode``, ``action_scale <= 0`` or ``frame_skip < 1``.

    Example:
        >>> env = PickCubeEnv()
        >>> obs, info = env.reset(seed=0)
        >>> obs.shape, env.action_space.shape
        ((14,), (4,))
        >>> obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        >>> 0.0 <= reward <= 1.0 and not terminated
        True
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}
    reward_max = 1.0  # the analytic potential divides by this (Meta-World's is 10)

    def __init__(self, render_mode: str | None = None, action_scale: float = 0.015, frame_skip: int = 20,
                 width: int = DEFAULT_IMAGE_SIZE, height: int = DEFAULT_IMAGE_SIZE,
                 camera_name: str = "corner2") -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode {render_mode!r} is not supported; use one of "
                             f"{self.metadata['render_modes']} (or None)")
        if action_scale <= 0 or frame_skip < 1:
            raise ValueError(f"action_scale must be > 0 and frame_skip >= 1, got {action_scale}, {frame_skip}")
        self.model = mujoco.MjModel.from_xml_string(scene_xml())
        self.data = mujoco.MjData(self.model)
        self.frame_skip, self.action_scale = int(frame_skip), float(action_scale)
        self.render_mode, self.width, self.height, self.camera_name = render_mode, width, height, camera_name
        self.metadata = {**self.metadata, "render_fps": int(round(1.0 / self.dt))}
        self._ids()
        self._home_qpos = self._settle_home()
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        # positions within 2 m of the robot base (the scene is ~1.3 m wide; the floor is 0.76 m down)
        low = np.array([-2.0] * 3 + [0.0] + [-2.0] * 3 + [-1.0] * 4 + [-2.0] * 3, np.float32)
        high = np.array([2.0] * 3 + [0.08] + [2.0] * 3 + [1.0] * 4 + [2.0] * 3, np.float32)
        self.observation_space = spaces.Box(low, high, dtype=np.float32)
        self._target = HOME_TCP.copy()
        self._goal = np.array([0.5, 0.1, 0.2])
        self._renderer: Any = None

    # ------------------------------------------------------------------------------------------ set-up
    def _ids(self) -> None:
        m = self.model
        name2id = lambda kind, name: mujoco.mj_name2id(m, kind, name)
        self._arm_qpos = np.array([m.jnt_qposadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS])
        self._arm_dof = np.array([m.jnt_dofadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, j)] for j in ARM_JOINTS])
        self._finger_qpos = np.array([m.jnt_qposadr[name2id(mujoco.mjtObj.mjOBJ_JOINT, j)] for j in FINGER_JOINTS])
        cube_joint = name2id(mujoco.mjtObj.mjOBJ_JOINT, "cube_joint")
        self._cube_qpos, self._cube_dof = m.jnt_qposadr[cube_joint], m.jnt_dofadr[cube_joint]
        self._tcp_site = name2id(mujoco.mjtObj.mjOBJ_SITE, "tcp")
        self._goal_site = name2id(mujoco.mjtObj.mjOBJ_SITE, "goal")
        self._cube_geom = name2id(mujoco.mjtObj.mjOBJ_GEOM, "cube")
        self._hand_body = name2id(mujoco.mjtObj.mjOBJ_BODY, "panda0_link7")
        fingers = [name2id(mujoco.mjtObj.mjOBJ_BODY, b) for b in ("panda0_leftfinger", "panda0_rightfinger")]
        self._finger_geoms = [set(np.flatnonzero(m.geom_bodyid == b)) for b in fingers]
        robot = name2id(mujoco.mjtObj.mjOBJ_BODY, "robot_base")
        # gravity compensation on the arm, as a torque-controlled Franka has: the weld then only tracks
        m.body_gravcomp[[b for b in range(m.nbody) if self._descends(b, robot)]] = 1.0
        # the model's joint damping (100) suits its joint-position servos; under a weld it lags 2-4 cm per step
        m.dof_damping[self._arm_dof] = 10.0
        self._hand_quat = np.zeros(4)
        mujoco.mju_mat2Quat(self._hand_quat, HAND_DOWN.flatten())

    def _descends(self, body: int, ancestor: int) -> bool:
        while body > 0:
            if body == ancestor:
                return True
            body = int(self.model.body_parentid[body])
        return False

    def _settle_home(self) -> np.ndarray:
        """The arm configuration holding the hand at the home TCP, pointing down (weld pulled, then kept)."""
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[self._arm_qpos] = READY_QPOS
        d.qpos[self._finger_qpos] = 0.04
        d.ctrl[:] = 0.04
        # the cube parked out of reach while the arm settles
        d.qpos[self._cube_qpos:self._cube_qpos + 7] = [0.5, 0.5, CUBE_HALF, 1, 0, 0, 0]
        self._set_mocap(HOME_TCP)
        mujoco.mj_step(self.model, d, nstep=1800)  # 3 s: the weld pulls the arm from READY_QPOS into place
        return d.qpos[self._arm_qpos].copy()

    def _set_mocap(self, tcp_target: np.ndarray) -> None:
        self.data.mocap_pos[0] = tcp_target + HAND_FROM_TCP
        self.data.mocap_quat[0] = self._hand_quat

    # ------------------------------------------------------------------------------------------ state
    @property
    def dt(self) -> float:
        """Seconds per control step."""
        return float(self.model.opt.timestep) * self.frame_skip

    @property
    def tcp_center(self) -> np.ndarray:
        """TCP position (between the finger pads), metres; the name Meta-World uses."""
        return self.data.site_xpos[self._tcp_site].copy()

    @property
    def cube_position(self) -> np.ndarray:
        """The cube's centre, metres."""
        return self.data.qpos[self._cube_qpos:self._cube_qpos + 3].copy()

    @property
    def goal_position(self) -> np.ndarray:
        """The goal, metres."""
        return self._goal.copy()

    def finger_opening(self) -> float:
        """The gap between the fingers.

        Returns:
            Metres, in [0, 0.08].
        """
        return float(np.clip(self.data.qpos[self._finger_qpos].sum(), 0.0, 0.08))

    def is_grasped(self) -> bool:
        """Whether both fingers touch the cube (contacts are a function of the configuration).

        Returns:
            True while the cube is held.
        """
        touch = [False, False]
        for c in self.data.contact[:self.data.ncon]:
            pair = {int(c.geom1), int(c.geom2)}
            if self._cube_geom in pair:
                other = (pair - {self._cube_geom}) or {self._cube_geom}
                for k, geoms in enumerate(self._finger_geoms):
                    touch[k] = touch[k] or bool(other & geoms)
        return all(touch)

    def _obs(self) -> np.ndarray:
        cube = self.data.qpos[self._cube_qpos:self._cube_qpos + 7]
        obs = np.concatenate([self.tcp_center, [self.finger_opening()], cube, self._goal]).astype(np.float32)
        return np.clip(obs, self.observation_space.low, self.observation_space.high)

    def evaluate_state(self, obs: np.ndarray | None = None, action: np.ndarray | None = None
                       ) -> tuple[float, dict[str, Any]]:
        """The normalised dense reward and the info of the current state.

        The Meta-World signature, so the analytic potential and collection treat both suites alike.

        Args:
            obs: unused (the state is the env's own).
            action: unused (the reward is a function of the state).

        Returns:
            ``(reward, info)``: the reward in [0, 1]; ``info`` with ``success``, ``grasp_success``, ``placed``,
            ``tcp_to_cube``, ``cube_to_goal``, ``cube_speed``, ``unscaled_reward``.
        """
        tcp, cube = self.tcp_center, self.cube_position
        d_reach, d_goal = float(np.linalg.norm(tcp - cube)), float(np.linalg.norm(cube - self._goal))
        grasped = self.is_grasped()
        cube_speed = float(np.linalg.norm(self.data.qvel[self._cube_dof:self._cube_dof + 3]))
        placed = d_goal < SUCCESS_DIST
        success = placed and cube_speed < STILL_SPEED
        reach, place = 1.0 - np.tanh(5.0 * d_reach), 1.0 - np.tanh(5.0 * d_goal)
        static = 1.0 - np.tanh(5.0 * float(np.linalg.norm(self.data.qvel[self._arm_dof])))
        raw = REWARD_TERMS if success else reach + grasped + grasped * place + placed * static
        info = {"success": float(success), "grasp_success": float(grasped), "placed": float(placed),
                "tcp_to_cube": d_reach, "cube_to_goal": d_goal, "cube_speed": cube_speed,
                "unscaled_reward": float(raw)}
        return float(raw / REWARD_TERMS), info

    # ------------------------------------------------------------------------------------------ gym API
    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict]:
        """The arm at home, the cube at a random place on the table, the goal at least 10 cm from it.

        Args:
            seed: reseeds the env's generator.
            options: unused.

        Returns:
            ``(obs, info)``, ``info`` as :meth:`evaluate_state`'s.
        """
        super().reset(seed=seed)
        d, rng = self.data, self.np_random
        mujoco.mj_resetData(self.model, d)
        d.qpos[self._arm_qpos] = self._home_qpos
        d.qpos[self._finger_qpos] = 0.04
        d.ctrl[:] = 0.04
        xy = rng.uniform(CUBE_XY_LOW, CUBE_XY_HIGH)
        yaw = rng.uniform(-0.25, 0.25)
        d.qpos[self._cube_qpos:self._cube_qpos + 7] = [*xy, TABLE_TOP + CUBE_HALF, np.cos(yaw / 2), 0, 0,
                                                        np.sin(yaw / 2)]
        while True:  # a goal at least 10 cm from the cube
            goal = rng.uniform(GOAL_LOW, GOAL_HIGH)
            if np.linalg.norm(goal - d.qpos[self._cube_qpos:self._cube_qpos + 3]) >= 0.1:
                break
        self._goal = goal
        self.model.site_pos[self._goal_site] = goal
        self._target = HOME_TCP.copy()
        self._set_mocap(self._target)
        mujoco.mj_forward(self.model, d)
        return self._obs(), self.evaluate_state()[1]

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control step: move the TCP target, set the fingers, run ``frame_skip`` physics steps.

        Args:
            action: (4,) in [-1, 1] (clipped): TCP displacement and the gripper command.

        Returns:
            ``(obs, reward, terminated, truncated, info)``: never terminated or truncated here (``gym.make``'s
            time limit truncates).

        Raises:
            ValueError: the action is not of shape (4,) or not finite.
        """
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (4,):
            raise ValueError(f"action must have shape (4,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action has non-finite values: {a}")
        a = np.clip(a, -1.0, 1.0)
        self._target = np.clip(self._target + a[:3] * self.action_scale, TCP_LOW, TCP_HIGH)
        self._set_mocap(self._target)
        self.data.ctrl[:] = 0.04 * (1.0 - a[3]) / 2.0
        mujoco.mj_step(self.model, self.data, nstep=self.frame_skip)
        # mj_step leaves positions, sites and contacts at the last substep's start: recompute them for the
        # final state, so observation and reward are functions of (qpos, qvel)
        mujoco.mj_forward(self.model, self.data)
        reward, info = self.evaluate_state()
        return self._obs(), reward, False, False, info

    def render(self) -> np.ndarray | None:
        """The ``camera_name`` view of the current state (full quality: shadows and reflections on).

        Returns:
            uint8 ``(height, width, 3)``; None without a ``render_mode`` (with a gymnasium warning).
        """
        if self.render_mode is None:
            gym.logger.warn("PickCubeEnv.render() called without a render_mode; make it with render_mode='rgb_array'")
            return None

        if self._renderer is None:
            self._renderer = MultiViewRenderer(RenderSpec(cameras=(self.camera_name,), width=self.width,
                                                          height=self.height, fast=False))
        return self._renderer.render(self)[0]

    def close(self) -> None:
        """Drop the renderer (the pool keeps it: :func:`~rewarding_dino_gym.rendering.renderer.release_renderers`)."""
        self._renderer = None
