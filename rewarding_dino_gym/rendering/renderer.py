"""Multi-camera rendering of a MuJoCo state, as a :class:`~rewarding_dino_gym.rendering.spec.RenderSpec` records it.

MuJoCo pitfalls handled here (measured on MuJoCo 3.3 with Mesa llvmpipe):

* when one ``mujoco.Renderer`` is garbage-collected while another lives, the survivor silently renders all-zero
  frames. Renderers therefore live in a process-wide pool, one per (model, resolution), and are only ever freed
  all together (:func:`release_renderers`), never one by one while others live. A constant frame raises
  :class:`BlankFrameError` instead of being stored or scored.
* Meta-World's corner cameras render upside down; ``rotate180`` turns them upright.
* shadows, reflections and MSAA off ("fast") renders a 224 px frame ~10x faster.
* llvmpipe pays each geom's vertex work whether or not the camera sees it: fast renders skip the geoms outside the
  view frustum (:mod:`.culling`; the same frame bytes, tested), e.g. the gripper view 0.30x of 0.1's render.

Cameras are the model's named cameras, or :class:`VirtualCamera` s the spec defines (``virtual_cameras``) for envs
without suitable named ones: a free camera (lookat, distance, azimuth, elevation) or one tracking a body.
"""

from __future__ import annotations

import atexit
import gc
import os
import warnings
from dataclasses import dataclass
from typing import Any

import numpy as np

from rewarding_dino_gym.rendering.headless_gl import use_headless_gl
from rewarding_dino_gym.rendering.meshes import simplified_model

use_headless_gl()  # before MuJoCo is imported: it reads MUJOCO_GL once

import mujoco  # noqa: E402

from rewarding_dino_gym.rendering.culling import (  # noqa: E402
    CULL_ENV,
    SceneGeoms,
    bounding_radii,
    cull_outside_frustum,
)
from rewarding_dino_gym.rendering.spec import (  # noqa: E402, F401  (re-exported: their 0.1 home)
    DEFAULT_CAMERAS,
    GRIPPER_CAMERA,
    METAWORLD_CAMERAS,
    PAPER_CAMERAS,
    UPSIDE_DOWN,
    RenderSpec,
    VirtualCamera,
)


class BlankFrameError(RuntimeError):
    """A rendered frame is constant (all black, typically the MuJoCo multi-renderer failure)."""


def _body_id(model: Any, name: str, what: str) -> int:
    body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if body < 0:
        names = [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) for i in range(model.nbody)]
        raise ValueError(f"{what} {name!r} is not a body of this model; it has {names}")
    return body

def place_virtual_camera(self: VirtualCamera, scene: Any, model: Any, data: Any) -> None:
    """Put a body-fixed camera's pose into ``scene`` (after ``update_scene``): its world position, forward
    (-z) and up (+y) axes from the body's current pose, and the headlight with it.

    Args:
        self: the camera (nothing is done unless it has a ``body``).
        scene: the renderer's ``mujoco.MjvScene``.
        model: the ``mujoco.MjModel``.
        data: the ``mujoco.MjData`` of the state being rendered.

    Raises:
        ValueError: the camera's body is not one of the model's.
    """
    if self.body is None:
        return
    b = _body_id(model, self.body, "body")
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, np.asarray(self.body_quat))
    xmat = data.xmat[b].reshape(3, 3) @ rot.reshape(3, 3)
    pos = data.xpos[b] + data.xmat[b].reshape(3, 3) @ np.asarray(self.body_pos)
    for cam in scene.camera:
        cam.pos[:], cam.forward[:], cam.up[:] = pos, -xmat[:, 2], xmat[:, 1]
    for i in range(scene.nlight):  # the headlight sits at the camera, as for a named camera
        if scene.lights[i].headlight:
            scene.lights[i].pos[:], scene.lights[i].dir[:] = pos, -xmat[:, 2]

def virtual_mjv_camera(self: VirtualCamera, model: Any) -> Any:
    """The ``mujoco.MjvCamera`` of a virtual camera.

    Args:
        self: the camera.
        model: the ``mujoco.MjModel`` it looks into.

    Returns:
        A free or tracking ``MjvCamera`` (a body-fixed camera is posed per frame by :func:`place_virtual_camera`).

    Raises:
        ValueError: ``track_body`` or ``body`` is not one of the model's bodies.
    """
    cam = mujoco.MjvCamera()
    cam.distance, cam.azimuth, cam.elevation = self.distance, self.azimuth, self.elevation
    cam.lookat[:] = self.lookat
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    if self.track_body is not None:
        cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
        cam.trackbodyid = _body_id(model, self.track_body, "track_body")
    if self.body is not None:
        _body_id(model, self.body, "body")  # checked here; posed per frame by place()
    return cam


@dataclass
class _PoolEntry:
    renderer: Any
    model: Any
    render_model: Any = None  # a simplified-mesh copy of ``model`` the renderer draws with (mesh_keep < 1)
    radii: tuple[np.ndarray, np.ndarray] | None = None  # bounding spheres of the drawn geoms/sites (culling)
    geoms: SceneGeoms | None = None  # numpy views of the renderer's scene geoms (culling)

    def sync(self) -> None:
        """Copy what envs change in their model at run time (goal markers' colours, object poses, sizes) into
        the render copy, so it draws the same scene as the sim model would."""
        if self.render_model is None:
            return
        for name in _MUTABLE_VISUALS:
            np.copyto(getattr(self.render_model, name), getattr(self.model, name))


# Model fields an env may change between resets that mjv_updateScene reads from the model (Meta-World moves
# bodies and recolours sites and geoms at reset; camera jitter moves cam_pos).
_MUTABLE_VISUALS = ("body_pos", "body_quat", "geom_pos", "geom_quat", "geom_size", "geom_rgba", "geom_matid",
                    "geom_group", "site_pos", "site_quat", "site_size", "site_rgba", "site_group", "cam_pos",
                    "cam_quat", "cam_fovy", "mat_rgba", "light_pos", "light_dir")


_POOL: dict[tuple[int, int, int, bool, float], _PoolEntry] = {}


def _get_renderer(model: Any, width: int, height: int, fast: bool, mesh_keep: float = 1.0) -> _PoolEntry:
    key = (id(model), width, height, fast, mesh_keep)
    entry = _POOL.get(key)
    if entry is not None and entry.model is model:
        return entry
    # Offscreen buffers above 640x480 need a larger framebuffer; MSAA samples are fixed at context creation.
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), width)
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), height)
    if fast:
        model.vis.quality.offsamples = 0
    # Simplified meshes: the renderer gets a copy of the model with decimated meshes and renders the sim's data
    # (same bodies and geoms, so update_scene(data) reads it as is); meshes upload to the context at creation.
    render_model = model
    if mesh_keep < 1.0:

        render_model = simplified_model(model, mesh_keep)
    renderer = mujoco.Renderer(render_model, height=height, width=width)
    global _ATEXIT_REGISTERED
    if not _ATEXIT_REGISTERED:
        # Registered after mujoco's EGL backend registered its own teardown, so (LIFO) ours runs first and
        # frees the contexts while the display is still alive.
        atexit.register(release_renderers)
        _ATEXIT_REGISTERED = True
    # The pool keeps a reference to the model so its id cannot be reused by another model while we live.
    _POOL[key] = _PoolEntry(renderer, model, None if render_model is model else render_model,
                            bounding_radii(render_model), _scene_geoms(renderer.scene))
    return _POOL[key]


def _scene_geoms(scene: Any) -> SceneGeoms | None:
    """The scene's geom views for culling, or None (render everything) where this MuJoCo lays mjvGeom out
    otherwise: culling is a speed-up, never a reason to fail."""
    try:
        return SceneGeoms(scene)
    except RuntimeError as e:
        warnings.warn(f"frustum culling is off: {e}", RuntimeWarning, stacklevel=3)
        return None


def release_renderers() -> None:
    """Close every pooled renderer at once (safe: no survivor is left to break), e.g. between tasks."""
    for entry in _POOL.values():
        try:
            entry.renderer.close()
        except Exception:  # a display already torn down at exit: nothing left to free
            pass
    _POOL.clear()
    gc.collect()


_ATEXIT_REGISTERED = False

def mujoco_handles(env: Any) -> tuple[Any, Any]:
    """The MuJoCo model and data of a gymnasium MuJoCo env (through wrappers).

    Args:
        env: the env (``env.unwrapped.model`` and ``env.unwrapped.data`` are read).

    Returns:
        ``(model, data)``.

    Raises:
        TypeError: it is not a MuJoCo env.
    """
    base = getattr(env, "unwrapped", env)
    model, data = getattr(base, "model", None), getattr(base, "data", None)
    if model is None or data is None or not hasattr(model, "ncam"):
        raise TypeError(f"{type(base).__name__} is not a MuJoCo env: it exposes no mujoco `model`/`data` "
                        "(expected env.unwrapped.model and env.unwrapped.data, as gymnasium MuJoCo envs and "
                        "Meta-World have)")
    return model, data


def camera_names(model: Any) -> list[str]:
    """The model's named cameras.

    Args:
        model: a ``mujoco.MjModel``.

    Returns:
        Their names, in the model's order.
    """
    return [mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_CAMERA, i) for i in range(model.ncam)]


class MultiViewRenderer:
    """Renders the spec's cameras of an env's current MuJoCo state.

    Works for any gymnasium MuJoCo env exposing ``model``/``data`` (Meta-World included). Frames are uint8
    ``(H, W, 3)``, upright. Constant frames raise :class:`BlankFrameError`.

    Args:
        spec: the cameras and pixel settings.
        cull: skip the geoms outside each camera's view frustum (fast specs only; the same frame bytes); None: on
            unless ``RDINO_FRUSTUM_CULL=0``.

    Example:
        gymnasium's Hopper names one camera, ``track``; a virtual camera adds a side view:

        >>> import gymnasium as gym
        >>> from rewarding_dino_gym import MultiViewRenderer, RenderSpec
        >>> env = gym.make("Hopper-v5")
        >>> _ = env.reset(seed=0)
        >>> spec = RenderSpec(cameras=("track", "side"), width=32, height=32, rotate180=(),
        ...                   virtual_cameras={"side": {"track_body": "torso", "distance": 3.0, "elevation": 0.0}})
        >>> r = MultiViewRenderer(spec)
        >>> r.check_cameras(env)
        >>> [f.shape for f in r.render(env)]
        [(32, 32, 3), (32, 32, 3)]
        >>> env.close()
    """

    def __init__(self, spec: RenderSpec, cull: bool | None = None) -> None:
        self.spec = spec
        # Frustum culling (fast specs only) leaves the frame's bytes as they are: cull=False is the reference path;
        # None: on unless the environment sets RDINO_FRUSTUM_CULL=0 (spawned vector-env workers inherit it)
        self.cull = os.environ.get(CULL_ENV, "1") != "0" if cull is None else cull
        self._nominal: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def check_cameras(self, env: Any) -> None:
        """Check, before the first frame, that ``env`` has every camera of the spec.

        Args:
            env: a MuJoCo env.

        Raises:
            TypeError: it is not a MuJoCo env.
            ValueError: a camera is neither one of its named cameras nor a virtual one of the spec, or a virtual
                camera's body is not one of its bodies.
        """
        model, _ = mujoco_handles(env)
        names = camera_names(model)
        unknown = [c for c in self.spec.cameras if c not in names and c not in self.spec.virtual_cameras]
        if unknown:
            raise ValueError(f"unknown camera(s) {unknown}; this model has {names}; define others in "
                             "RenderSpec.virtual_cameras (a free or body-tracking camera)")
        for v in self.spec.virtual_cameras.values():
            virtual_mjv_camera(v, model)  # a track_body the model lacks fails here, not mid-episode

    def render(self, env: Any) -> list[np.ndarray]:
        """The spec's views of ``env``'s current state.

        Args:
            env: a MuJoCo env.

        Returns:
            One uint8 ``(height, width, 3)`` frame per camera, in the spec's order, upright.

        Raises:
            TypeError: it is not a MuJoCo env.
            ValueError: an unknown camera.
            BlankFrameError: a frame came out constant.
        """
        model, data = mujoco_handles(env)
        s = self.spec
        entry = _get_renderer(model, s.width, s.height, s.fast, s.mesh_keep)
        entry.sync()
        renderer = entry.renderer
        frames = []
        for cam in s.cameras:
            virtual = s.virtual_cameras.get(cam)
            try:
                renderer.update_scene(data, camera=virtual_mjv_camera(virtual, model) if virtual else cam)
            except (ValueError, KeyError) as e:
                raise ValueError(f"unknown camera {cam!r}; this model has {camera_names(model)}") from e
            if virtual is not None:
                place_virtual_camera(virtual, renderer.scene, model, data)
            if s.fast:
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
                renderer.scene.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = 0
                if self.cull and entry.geoms is not None:
                    cull_outside_frustum(entry.geoms, entry.radii, s.width / s.height)
            img = renderer.render()
            if cam in s.rotate180:
                img = img[::-1, ::-1]
            img = np.ascontiguousarray(img)
            if img.min() == img.max():
                raise BlankFrameError(
                    f"camera {cam!r} rendered a constant frame (value {int(img.min())}): typically a second "
                    "mujoco.Renderer was garbage-collected in this process. Keep one renderer per process "
                    "(rewarding_dino_gym.rendering.renderer pools them) or call release_renderers() before making "
                    "new ones.")
            frames.append(img)
        return frames

    # ------------------------------------------------------------------------------- gripper-camera jitter
    def jitter_gripper_camera(self, env: Any, rng: np.random.Generator) -> np.ndarray:
        """Offset the gripper camera's pose within the spec's bounds (``jitter_pos``, ``jitter_rot_deg``).

        Offsets are applied to the nominal pose (remembered on first use), so they never accumulate.

        Args:
            env: a MuJoCo env (its model's camera pose is changed).
            rng: draws the offsets.

        Returns:
            ``[dx, dy, dz, rx, ry, rz]`` (m, degrees), float32.

        Raises:
            ValueError: the gripper camera is virtual or not one of the model's.
        """
        model, _ = mujoco_handles(env)
        if self.spec.gripper_camera in self.spec.virtual_cameras:
            raise ValueError(f"gripper camera {self.spec.gripper_camera!r} is a virtual camera: pose jitter needs a "
                             "named model camera (set jitter_pos = jitter_rot_deg = 0)")
        cam_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, self.spec.gripper_camera)
        if cam_id < 0:
            raise ValueError(f"gripper camera {self.spec.gripper_camera!r} not in {camera_names(model)}")
        key = id(model)
        if key not in self._nominal:
            self._nominal[key] = (model.cam_pos[cam_id].copy(), model.cam_quat[cam_id].copy())
        pos0, quat0 = self._nominal[key]
        dpos = rng.uniform(-self.spec.jitter_pos, self.spec.jitter_pos, 3)
        drot = rng.uniform(-self.spec.jitter_rot_deg, self.spec.jitter_rot_deg, 3)
        dq = np.zeros(4)
        mujoco.mju_euler2Quat(dq, np.deg2rad(drot), "xyz")
        q = np.zeros(4)
        mujoco.mju_mulQuat(q, quat0, dq)
        model.cam_pos[cam_id] = pos0 + dpos
        model.cam_quat[cam_id] = q
        return np.concatenate([dpos, drot]).astype(np.float32)
