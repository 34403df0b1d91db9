"""View-frustum culling of a MuJoCo scene: skip the geoms a camera cannot see, with pixels unchanged.

On a CPU (Mesa llvmpipe) a Meta-World view's cost is its triangles' vertex work, paid for every geom in the scene
whether or not the camera sees it (measured, window-close-v3, 64 px, ``mesh_keep`` 0.2: 38 of the 44 geoms put no
pixel into the gripper camera's frame, which renders 2.2 ms with them and 0.5 ms without; per-draw-call overhead is
~10 us, so merging geoms into fewer draw calls saves little, see ``benchmarks/bench_roofline.py``).
:func:`cull_outside_frustum` marks every geom whose bounding sphere lies wholly outside the camera's view frustum
``mjGEOM_NONE``, which ``mjr_render`` skips. A triangle outside the frustum makes no fragment, so the frame is the
same bytes (tested over random states, tasks and cameras); it is only done without shadows and reflections
(``RenderSpec.fast``), where a geom out of view cannot darken or mirror into it. Not a pixel setting, so not a
:class:`~.spec.RenderSpec` field: records made before it stay valid.
"""

from __future__ import annotations

import ctypes
from typing import Any

import mujoco
import numpy as np

#: set to "0" to render without culling (the reference path of tests and benchmarks; pixels are the same)
CULL_ENV = "RDINO_FRUSTUM_CULL"
NONE = int(mujoco.mjtGeom.mjGEOM_NONE)
_GEOM, _SITE = int(mujoco.mjtObj.mjOBJ_GEOM), int(mujoco.mjtObj.mjOBJ_SITE)
#: bounding spheres are grown by this factor and margin (m): float32 transforms and the rasteriser's clip guard
#: band are far smaller, so a sphere is never culled while a pixel of its geom could still be drawn
_GROW, _MARGIN = 1.02, 1e-3


def bounding_radii(model: Any) -> tuple[np.ndarray, np.ndarray]:
    """Bounding-sphere radii of the model's geoms and sites about their frames' origins (``inf``: never culled).

    Mesh geoms are bounded by their vertices as this model holds them (a simplified render copy's vertices may
    move outside the original mesh's ``geom_rbound``); planes (``rbound`` 0, infinite) are never culled.

    Args:
        model: a ``mujoco.MjModel`` (the one the renderer draws).

    Returns:
        ``(geom radii, site radii)`` in metres, grown by a safety margin.
    """
    geom = np.asarray(model.geom_rbound, np.float64).copy()
    for g in np.flatnonzero(np.asarray(model.geom_type) == int(mujoco.mjtGeom.mjGEOM_MESH)):
        mesh = int(model.geom_dataid[g])
        va, vn = int(model.mesh_vertadr[mesh]), int(model.mesh_vertnum[mesh])
        geom[g] = max(geom[g], float(np.linalg.norm(model.mesh_vert[va:va + vn], axis=1).max(initial=0.0)))
    geom[geom <= 0] = np.inf
    size = np.asarray(model.site_size, np.float64)
    # covers every site type: sphere r, capsule r + h, cylinder hypot(r, h), box/ellipsoid norm of half-sizes
    site = np.maximum(np.linalg.norm(size, axis=1), size[:, 0] + size[:, 1])
    return geom * _GROW + _MARGIN, site * _GROW + _MARGIN


class SceneGeoms:
    """Numpy views of an ``MjvScene``'s geom array (type, object, position): the per-frame cull reads and marks
    every geom at once instead of through ~100 Python attribute accesses (~30 us per frame at 44 geoms).

    The layout is read off the bindings (field addresses of the first two geoms) and checked against them, so a
    MuJoCo whose ``mjvGeom`` differs raises here, at renderer creation, not silently in a frame.

    Args:
        scene: a ``mujoco.MjvScene`` (a renderer's ``scene``); the views point into its memory.

    Raises:
        RuntimeError: this MuJoCo lays ``mjvGeom`` out otherwise.
    """

    def __init__(self, scene: Any) -> None:
        g0, g1 = scene.geoms[0], scene.geoms[1]
        addr = lambda a: int(a.__array_interface__["data"][0])  # noqa: E731
        size, pos, stride = addr(g0.size), addr(g0.pos), addr(g1.size) - addr(g0.size)
        base = size - 8 * 4  # eight ints precede size[3]: type dataid objtype objid category matid texcoord segid
        if stride % 4 or pos - size != 12 or stride <= 0:
            raise RuntimeError(f"unexpected mjvGeom layout (stride {stride}, pos - size {pos - size})")
        words = stride // 4
        buf = (ctypes.c_int32 * (words * int(scene.maxgeom))).from_address(base)
        self.ints = np.frombuffer(buf, np.int32).reshape(int(scene.maxgeom), words)
        self.floats = self.ints.view(np.float32)
        self.scene = scene  # the views point into its memory: keep it alive with them
        # a scratch geom (the scene is refilled by every update); its pos is written too, because a new scene's
        # memory is uninitialised and a NaN there never equals itself (culling was then off at random)
        g0.type, g0.objtype, g0.objid = 3, 5, 7
        g0.pos[:] = (0.25, -0.5, 0.75)
        if tuple(self.ints[0, [0, 2, 3]]) != (3, 5, 7) or tuple(self.floats[0, 11:14]) != (0.25, -0.5, 0.75):
            raise RuntimeError("unexpected mjvGeom layout: type/objtype/objid/pos not at the offsets assumed")

    def kinds(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The kinds of the scene's first geoms.

        Args:
            n: how many geoms.

        Returns:
            ``(type, objtype, objid)``, int32 views (writing ``type`` writes the scene).
        """
        return self.ints[:n, 0], self.ints[:n, 2], self.ints[:n, 3]

    def positions(self, n: int) -> np.ndarray:
        """The world positions of the scene's first geoms.

        Args:
            n: how many geoms.

        Returns:
            float32 ``(n, 3)``, a view.
        """
        return self.floats[:n, 11:14]


def cull_outside_frustum(geoms: SceneGeoms, radii: tuple[np.ndarray, np.ndarray], aspect: float) -> int:
    """Mark the scene's model geoms and sites that lie wholly outside its camera's frustum; returns how many.

    Args:
        geoms: :class:`SceneGeoms` of an ``MjvScene`` just filled by ``mjv_updateScene`` (its camera set).
        radii: :func:`bounding_radii` of the model the scene was made from.
        aspect: the viewport's width / height (the frustum's horizontal extent follows it, as in ``mjr_render``).

    Returns:
        How many geoms were marked (0 for an orthographic camera or an empty scene).
    """
    scene = geoms.scene
    n = int(scene.ngeom)
    cam = mujoco.mjv_averageCamera(scene.camera[0], scene.camera[1])  # the mono view mjr_render draws
    if n == 0 or cam.orthographic:
        return 0
    kind, objtype, objid = geoms.kinds(n)
    is_geom, is_site = (objtype == _GEOM) & (kind != NONE), (objtype == _SITE) & (kind != NONE)
    radius = np.full(n, np.inf)
    radius[is_geom] = radii[0][objid[is_geom]]
    radius[is_site] = radii[1][objid[is_site]]
    outside = _outside(geoms.positions(n).astype(np.float64), radius, cam, aspect)
    kind[outside] = NONE  # writes into the scene: mjr_render skips mjGEOM_NONE
    return int(outside.sum())


def _outside(centre: np.ndarray, radius: np.ndarray, cam: Any, aspect: float) -> np.ndarray:
    """Spheres wholly outside the camera's perspective frustum (``glFrustum`` of mjr_render's values)."""
    forward = _unit(np.asarray(cam.forward, np.float64))
    right = _unit(_cross(forward, np.asarray(cam.up, np.float64)))
    up = _cross(right, forward)
    near, far = float(cam.frustum_near), float(cam.frustum_far)
    half = float(cam.frustum_width) or 0.5 * aspect * (cam.frustum_top - cam.frustum_bottom)
    left, rightx = cam.frustum_center - half, cam.frustum_center + half
    bottom, top = float(cam.frustum_bottom), float(cam.frustum_top)
    # the six planes' inward unit normals; the four sides pass through the eye, near/far are offset along forward
    normals = np.stack([forward, -forward,
                        _unit(near * right - left * forward), _unit(rightx * forward - near * right),
                        _unit(near * up - bottom * forward), _unit(top * forward - near * up)])
    eye = np.asarray(cam.pos, np.float64)
    offsets = normals @ eye + np.array([near, -far, 0.0, 0.0, 0.0, 0.0])
    return ((centre @ normals.T - offsets) < -radius[:, None]).any(axis=1)


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    # np.cross's axis handling costs ~30 us per call, more than the rest of a 3-vector's arithmetic
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.sqrt(v @ v)
