"""robosuite tasks (extra ``[robosuite]``) as gymnasium MuJoCo envs, with scripted experts and task specs.

:class:`RobosuiteEnv` is a gymnasium env over a robosuite manipulation env (``Lift``, ``Stack``), made the way the
rest of the library expects a MuJoCo env: ``model``/``data`` for rendering its named cameras
(``robot0_eye_in_hand``, a gripper view, and ``agentview``, a scene view), ``tcp_center``, ``info["success"]`` from
robosuite's ``_check_success()``, robosuite's staged dense reward (``reward_shaping=True``) as its reward, and
``reset(seed=)`` that fixes the layout (robosuite samples placements from numpy's global RNG; it is seeded from
the env's own generator for the reset and restored after, so nothing else in the process is affected).

The observation is a flat float32 vector of fixed layout (:data:`OBS_KEYS`: the end effector, the fingers, the
arm's joints, then the task's objects), so :class:`LiftExpert` and :class:`StackExpert` act on the observation
alone. :func:`task_spec` gives the :class:`~.spec.TaskSpec` of each task (``rdino collect --task-files``
reads the same from ``examples/robosuite/*.json``).

Example:
    >>> # not run: robosuite is an optional extra (pip install -e ".[robosuite]") the docs test does not install
    >>> env = RobosuiteEnv("Lift", seed=0)  # doctest: +SKIP
    >>> obs, info = env.reset(seed=0)  # doctest: +SKIP
    >>> obs.shape, info["success"]  # doctest: +SKIP
    ((42,), False)
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from scipy.spatial.transform import Rotation

from rewarding_dino_gym.rendering.headless_gl import use_headless_gl
from rewarding_dino_gym.tasks.spec import TaskSpec

use_headless_gl()

ROBOT_KEYS: tuple[tuple[str, int], ...] = (
    ("robot0_eef_pos", 3), ("robot0_eef_quat", 4), ("robot0_gripper_qpos", 2), ("robot0_gripper_qvel", 2),
    ("robot0_joint_pos_cos", 7), ("robot0_joint_pos_sin", 7), ("robot0_joint_vel", 7))
OBJECT_KEYS: dict[str, tuple[tuple[str, int], ...]] = {
    "Lift": (("cube_pos", 3), ("cube_quat", 4), ("gripper_to_cube_pos", 3)),
    "Stack": (("cubeA_pos", 3), ("cubeA_quat", 4), ("cubeB_pos", 3), ("cubeB_quat", 4),
              ("gripper_to_cubeA", 3), ("gripper_to_cubeB", 3), ("cubeA_to_cubeB", 3)),
}
OBS_KEYS: dict[str, tuple[tuple[str, int], ...]] = {t: ROBOT_KEYS + o for t, o in OBJECT_KEYS.items()}
CAMERAS = ("robot0_eye_in_hand", "agentview")
PROMPTS = {
    "Lift": (("lift the red cube", "pick up the cube", "raise the cube off the table", "grasp the cube and lift it"),
             ("lift the block up", "take the cube up from the table")),
    "Stack": (("stack the red cube on the green cube", "put the red block on top of the green block",
               "place the red cube onto the green one", "pick up the red cube and stack it"),
              ("set the red block on the green block", "build a tower of the two cubes")),
}


def obs_slices(task: str) -> dict[str, slice]:
    """Where each observation key lies in :class:`RobosuiteEnv`'s flat observation of ``task``.

    Args:
        task: ``"Lift"`` or ``"Stack"``.

    Returns:
        Observation key -> its slice of the flat vector (:data:`OBS_KEYS` order).

    Raises:
        ValueError: another task.

    Example:
        >>> obs_slices("Lift")["cube_pos"]
        slice(32, 35, None)
    """
    if task not in OBS_KEYS:
        raise ValueError(f"robosuite task {task!r} has no observation layout here; known: {sorted(OBS_KEYS)}")
    out, i = {}, 0
    for key, n in OBS_KEYS[task]:
        out[key] = slice(i, i + n)
        i += n
    return out


class RobosuiteEnv(gym.Env[np.ndarray, np.ndarray]):
    """A robosuite manipulation task as a gymnasium MuJoCo env (see the module doc).

    Args:
        task: ``"Lift"`` or ``"Stack"``.
        seed: fixes the env's randomness (None: fresh entropy); ``reset(seed=)`` reseeds it.
        horizon: steps per episode (truncation).
        robots: passed to ``robosuite.make``.
        control_freq: passed to ``robosuite.make``.
        **robosuite_kwargs: passed to ``robosuite.make``.

    Raises:
        ImportError: robosuite is not installed (the ``[robosuite]`` extra).
        ValueError: an unknown task.
    """

    metadata = {"render_modes": []}

    def __init__(self, task: str = "Lift", seed: int | None = None, horizon: int = 200, robots: str = "Panda",
                 control_freq: int = 20, **robosuite_kwargs: Any) -> None:
        import robosuite  # the optional extra; its import costs seconds (numba), so only when an env is made

        self.task, self.horizon = task, int(horizon)
        self._slices = obs_slices(task)
        self._env = robosuite.make(task, robots=robots, has_renderer=False, has_offscreen_renderer=False,
                                   use_camera_obs=False, reward_shaping=True, control_freq=control_freq,
                                   horizon=self.horizon, ignore_done=True, hard_reset=False, **robosuite_kwargs)
        # robosuite's own renderers draw only geom group 1 (visual); a plain mujoco.Renderer draws group 0 too,
        # robosuite's collision geoms: hide those (alpha 0 changes the pixels only, never the physics)
        self.model.geom_rgba[self.model.geom_group == 0, 3] = 0.0
        low, high = self._env.action_spec
        self.action_space = gym.spaces.Box(low.astype(np.float32), high.astype(np.float32), dtype=np.float32)
        dim = sum(n for _, n in OBS_KEYS[task])
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        self._t, self._obs = 0, None
        self.np_random, _ = gym.utils.seeding.np_random(seed)

    @property
    def model(self) -> Any:
        """The ``mujoco.MjModel`` (hard_reset=False keeps it for the env's life, so renderers stay valid)."""
        return self._env.sim.model._model

    @property
    def data(self) -> Any:
        """The ``mujoco.MjData``."""
        return self._env.sim.data._data

    @property
    def tcp_center(self) -> np.ndarray:
        """The end effector's position (m), as of the last observation."""
        return np.asarray(self._obs["robot0_eef_pos"], np.float64).copy()

    def _flat(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        self._obs = obs
        parts = [np.asarray(obs[k], np.float32).reshape(-1) for k, _ in OBS_KEYS[self.task]]
        return np.concatenate(parts)

    def reset(self, *, seed: int | None = None, options: dict | None = None) -> tuple[np.ndarray, dict]:
        """Reset robosuite's env, its placements drawn from this env's generator.

        Args:
            seed: reseeds the env's generator; None: continue its stream.
            options: unused.

        Returns:
            ``(obs, info)``: the flat observation, ``info["success"]``.
        """
        super().reset(seed=seed)
        state = np.random.get_state()  # robosuite samples from the global RNG: seed it from ours, then restore
        try:
            np.random.seed(int(self.np_random.integers(2**32)))
            obs = self._env.reset()
        finally:
            np.random.set_state(state)
        self._t = 0
        return self._flat(obs), {"success": bool(self._env._check_success())}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """One control step (the action clipped to the action space).

        Args:
            action: the OSC_POSE controller's action.

        Returns:
            ``(obs, reward, terminated, truncated, info)``: robosuite's staged dense reward, never terminated,
            truncated after ``horizon`` steps, ``info["success"]``.
        """
        obs, reward, _, info = self._env.step(np.clip(np.asarray(action, np.float64), self.action_space.low,
                                                      self.action_space.high))
        self._t += 1
        return (self._flat(obs), float(reward), False, self._t >= self.horizon,
                {**info, "success": bool(self._env._check_success())})

    def close(self) -> None:
        """Close robosuite's env."""
        self._env.close()


def _move(delta: np.ndarray, gripper: float, gain: float = 12.0, yaw_deg: float = 0.0) -> np.ndarray:
    """An OSC_POSE action: translate by ``delta`` (m, proportional, clipped), turn about z by ``yaw_deg``
    (proportional; +: counter-clockwise seen from above), set the gripper."""
    a = np.zeros(7, np.float32)
    a[:3] = np.clip(gain * delta, -1.0, 1.0)
    a[5] = np.clip(0.05 * yaw_deg, -1.0, 1.0)
    a[6] = gripper
    return a


def _yaw_deg(quat_xyzw: np.ndarray) -> float:
    return float(Rotation.from_quat(quat_xyzw).as_euler("xyz", degrees=True)[2])


def yaw_error(obs: np.ndarray, s: dict[str, slice], obj: str) -> float:
    """Degrees to turn the gripper so its fingers close on two faces of the cube (a cube repeats every 90
    degrees; a diagonal grasp does not hold).

    Args:
        obs: the flat observation.
        s: its layout (:func:`obs_slices`).
        obj: the cube's observation prefix (``"cube"``, ``"cubeA"``).

    Returns:
        The turn in degrees, in [-45, 45).
    """
    err = _yaw_deg(obs[s[f"{obj}_quat"]]) - _yaw_deg(obs[s["robot0_eef_quat"]])
    return (err + 45.0) % 90.0 - 45.0


OPEN, CLOSE = -1.0, 1.0


class _PickExpert:
    """Scripted pick: above the object, down, close, then carry to a target; decided from the observation alone.

    Stateless: each phase is read off the observation (distances, the fingers' gap), so the expert resumes
    wherever a random policy left the arm (collection hands over between them).
    """

    task = ""
    obj = ""
    hover = 0.08

    def __init__(self) -> None:
        self.s = obs_slices(self.task)

    def target(self, obs: np.ndarray, held: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def get_action(self, obs: np.ndarray) -> np.ndarray:
        s = self.s
        eef, obj = obs[s["robot0_eef_pos"]], obs[s[f"{self.obj}_pos"]]
        gap = float(obs[s["robot0_gripper_qpos"]][0] - obs[s["robot0_gripper_qpos"]][1])
        to_obj = obj - eef
        if np.linalg.norm(to_obj) < 0.04 and 0.02 < gap < 0.05:  # the fingers are closed on the object: carry it
            return _move(self.target(obs, obj) - obj, CLOSE)
        if np.linalg.norm(to_obj) < 0.012:  # around it: close
            return _move(np.zeros(3), CLOSE)
        turn = yaw_error(obs, s, self.obj)
        if np.linalg.norm(to_obj[:2]) > 0.01 or abs(turn) > 5:  # line up above it first, fingers open
            return _move(obj + np.array([0.0, 0.0, self.hover]) - eef, OPEN, yaw_deg=turn)
        return _move(to_obj, OPEN, yaw_deg=turn)


# robosuite's table top is at z = 0.8 m (its arenas' default table_offset); Lift succeeds 0.04 m above it
LIFT_Z = 1.0


class LiftExpert(_PickExpert):
    """Lift: grasp the cube and raise it to 0.2 m above the table (``get_action(obs)``, from the observation
    alone)."""

    task, obj = "Lift", "cube"

    def target(self, obs: np.ndarray, held: np.ndarray) -> np.ndarray:
        """Where to carry the held cube: straight up to :data:`LIFT_Z`.

        Args:
            obs: the flat observation.
            held: the cube's position.

        Returns:
            The target position (m).
        """
        return np.array([held[0], held[1], LIFT_Z])


class StackExpert(_PickExpert):
    """Stack: grasp cube A, carry it above cube B, lower it on top (``get_action(obs)``, from the observation
    alone)."""

    task, obj = "Stack", "cubeA"

    def target(self, obs: np.ndarray, held: np.ndarray) -> np.ndarray:
        """Where to carry cube A: clear of the table, above cube B, then onto it.

        Args:
            obs: the flat observation.
            held: cube A's position.

        Returns:
            The target position (m).
        """
        b = obs[self.s["cubeB_pos"]]
        above = b + np.array([0.0, 0.0, 0.06])
        if np.linalg.norm((held - b)[:2]) > 0.01:  # lift clear, then across
            return np.array([*above[:2], max(held[2], above[2] + 0.03)]) if held[2] < above[2] else above
        return b + np.array([0.0, 0.0, 0.045])

    def get_action(self, obs: np.ndarray) -> np.ndarray:
        """The pick's action, opening the gripper once cube A rests on cube B.

        Args:
            obs: the flat observation.

        Returns:
            The OSC_POSE action (7,).
        """
        a = super().get_action(obs)
        a_to_b = obs[self.s["cubeA_to_cubeB"]]
        if a[6] == CLOSE and np.linalg.norm(a_to_b[:2]) < 0.01 and abs(a_to_b[2] + 0.045) < 0.01:
            a[:3], a[6] = 0.0, OPEN  # resting on B: let go
        return a


EXPERTS = {"Lift": LiftExpert, "Stack": StackExpert}


def expert(task: str) -> _PickExpert:
    """The scripted expert of ``task`` (a TaskSpec's ``expert``).

    Args:
        task: ``"Lift"`` or ``"Stack"``.

    Returns:
        A :class:`LiftExpert` or :class:`StackExpert`.

    Raises:
        ValueError: another task.
    """
    if task not in EXPERTS:
        raise ValueError(f"no scripted expert for robosuite task {task!r}; known: {sorted(EXPERTS)}")
    return EXPERTS[task]()


def task_spec(task: str, horizon: int = 200) -> TaskSpec:
    """The :class:`~.spec.TaskSpec` of robosuite ``task`` (name ``robosuite-<task lower>``).

    Args:
        task: ``"Lift"`` or ``"Stack"``.
        horizon: steps per episode.

    Returns:
        The spec (its env and expert: this module's).

    Raises:
        KeyError: another task.

    Example:
        >>> spec = task_spec("Lift")
        >>> spec.name, spec.cameras
        ('robosuite-lift', ('robot0_eye_in_hand', 'agentview'))
    """
    prompts, held_out = PROMPTS[task]
    return TaskSpec(name=f"robosuite-{task.lower()}", env="rewarding_dino_gym.tasks.robosuite_envs:RobosuiteEnv",
                    env_kwargs={"task": task, "horizon": horizon}, prompts=prompts, held_out_prompts=held_out,
                    expert="rewarding_dino_gym.tasks.robosuite_envs:expert", expert_kwargs={"task": task},
                    action_repeat=5, cameras=CAMERAS, gripper_camera=CAMERAS[0], rotate180=(), suite="robosuite")
