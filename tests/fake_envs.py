"""Tiny, well-formed gymnasium envs for tests: a MuJoCo point mass with named cameras, and scripted fakes."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

POINT_XML = """
<mujoco model="point">
  <option timestep="0.02"/>
  <visual><global offwidth="256" offheight="256"/></visual>
  <asset>
    <texture name="grid" type="2d" builtin="checker" rgb1=".2 .3 .4" rgb2=".6 .7 .8" width="64" height="64"/>
    <material name="grid" texture="grid" texrepeat="4 4"/>
  </asset>
  <worldbody>
    <light pos="0 0 3" dir="0 0 -1"/>
    <geom name="floor" type="plane" size="1 1 0.1" material="grid"/>
    <geom name="goal" type="sphere" pos="0.5 0.5 0.05" size="0.05" rgba="0 1 0 1" contype="0" conaffinity="0"/>
    <camera name="corner" pos="1.2 -1.2 1.2" xyaxes="1 1 0 -0.5 0.5 1"/>
    <camera name="topview" pos="0 0 2" xyaxes="1 0 0 0 1 0"/>
    <camera name="void" pos="0 0 -5" xyaxes="1 0 0 0 1 0"/>
    <body name="hand" pos="0 0 0.1">
      <joint name="x" type="slide" axis="1 0 0" damping="1"/>
      <joint name="y" type="slide" axis="0 1 0" damping="1"/>
      <geom type="box" size="0.05 0.05 0.05" rgba="0.8 0.2 0.2 1" mass="0.1"/>
      <camera name="gripperPOV" pos="0 0 0.3" xyaxes="1 0 0 0 1 0"/>
    </body>
  </worldbody>
  <actuator>
    <motor joint="x" gear="1" ctrlrange="-1 1"/>
    <motor joint="y" gear="1" ctrlrange="-1 1"/>
  </actuator>
</mujoco>
"""

GOAL = np.array([0.5, 0.5])


class PointMassEnv(gym.Env):
    """A MuJoCo point mass that should reach a goal; dense reward in [0, 1], ``success`` within 0.1 m.

    Exposes ``model``/``data`` like gymnasium's MuJoCo envs, and ``tcp_center`` like Meta-World.
    """

    metadata = {"render_modes": []}

    def __init__(self, max_steps: int = 50) -> None:
        import mujoco

        self.model = mujoco.MjModel.from_xml_string(POINT_XML)
        self.data = mujoco.MjData(self.model)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (4,), np.float64)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.max_steps = max_steps
        self._t = 0

    @property
    def tcp_center(self) -> np.ndarray:
        return np.array([*self.data.qpos[:2], 0.1])

    def _obs(self) -> np.ndarray:
        return np.concatenate([self.data.qpos[:2], self.data.qvel[:2]]).astype(np.float64)

    def dense_reward(self) -> float:
        return float(1.0 - min(np.linalg.norm(self.data.qpos[:2] - GOAL) / 1.5, 1.0))

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        import mujoco

        super().reset(seed=seed)
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[:2] = self.np_random.uniform(-0.5, 0.0, 2)
        mujoco.mj_forward(self.model, self.data)
        self._t = 0
        return self._obs(), {"success": False}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        import mujoco

        self.data.ctrl[:] = np.clip(action, -1, 1)
        for _ in range(5):
            mujoco.mj_step(self.model, self.data)
        self._t += 1
        success = bool(np.linalg.norm(self.data.qpos[:2] - GOAL) < 0.1)
        return self._obs(), self.dense_reward(), False, self._t >= self.max_steps, {"success": success}


class ScriptedSuccessEnv(gym.Env):
    """Non-MuJoCo env whose ``success`` follows a fixed script, for policy-switching tests."""

    def __init__(self, script: list[bool]) -> None:
        self.script = script
        self.observation_space = gym.spaces.Box(-1, 1, (3,), np.float32)
        self.action_space = gym.spaces.Box(-1, 1, (4,), np.float32)
        self._t = 0

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        self._t = 0
        return np.zeros(3, np.float32), {}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict]:
        success = self.script[self._t]
        self._t += 1
        return np.zeros(3, np.float32), float(success), False, self._t >= len(self.script), {"success": success}


class PointMassExpert:
    """Drives the point mass straight to the goal (the fake task's expert, from the observation only)."""

    def get_action(self, obs: np.ndarray) -> np.ndarray:
        return np.clip(4.0 * (GOAL - obs[:2]) - 0.5 * obs[2:4], -1, 1).astype(np.float32)


def point_progress(env: gym.Env) -> float:
    """The fake task's label, a callable of the env: minus the distance to the goal."""
    return -float(np.linalg.norm(env.unwrapped.data.qpos[:2] - GOAL))


def point_near_goal(env: gym.Env) -> bool:
    """The fake task's success test, a callable of the env (stricter than the env's own 0.1 m)."""
    return bool(np.linalg.norm(env.unwrapped.data.qpos[:2] - GOAL) < 0.05)
