"""Simplified visual meshes for cheaper renders: a render-only copy of a MuJoCo model with decimated meshes.

On a CPU (Mesa llvmpipe) the Sawyer's visual meshes cost most of a Meta-World view (window-close-v3: 18 mesh
geoms, 67,359 of the model's 67,883 triangles). :func:`simplified_model` returns a copy of the model whose meshes
of more than ``min_faces`` triangles are decimated (quadric edge collapse, ``fast-simplification``) to a fraction
``keep`` of their faces, in place: vertices, faces and smooth per-vertex normals are written at the same
addresses, counts shrink, everything else (bodies, geoms, cameras, materials) is the model's own. So the copy
renders the sim model's ``MjData`` as it is (``Renderer(copy).update_scene(data)``) and physics never sees the
simplified meshes. Decimation is deterministic (same input bytes, same output), cached per process by the
mesh's bytes. :class:`~.spec.RenderSpec` ``mesh_keep`` selects it, so collection, training data and shaping
agree and heads record it.

Example:
    >>> from rewarding_dino_gym.tasks.factory import make_metaworld_env
    >>> model = make_metaworld_env("window-close-v3").unwrapped.model
    >>> light = simplified_model(model, 0.2)
    >>> triangle_count(model), triangle_count(light) < 0.25 * triangle_count(model)
    (67883, True)
    >>> mesh_digest(light) == mesh_digest(simplified_model(model, 0.2))  # deterministic
    True
"""

from __future__ import annotations

import copy
import hashlib
from functools import lru_cache
from typing import Any

import fast_simplification
import numpy as np

#: meshes with at most this many triangles are left as they are (small parts: little to gain, shape to lose)
MIN_FACES = 200


def check_keep(keep: float) -> float:
    """The fraction of triangles to keep, validated.

    Args:
        keep: the fraction.

    Returns:
        ``keep`` as a float.

    Raises:
        ValueError: ``keep`` is not in (0, 1].
    """
    if not 0.0 < float(keep) <= 1.0:
        raise ValueError(f"mesh_keep must be in (0, 1] (the fraction of each mesh's triangles kept), got {keep}")
    return float(keep)


def simplified_model(model: Any, keep: float, min_faces: int = MIN_FACES) -> Any:
    """A copy of ``model`` with every mesh over ``min_faces`` triangles decimated to ``keep`` of its faces.

    Args:
        model: a ``mujoco.MjModel`` (not changed).
        keep: the fraction of each mesh's faces kept, in (0, 1] (1: an unchanged copy).
        min_faces: meshes with at most this many triangles are left as they are.

    Returns:
        The copy (render it with the original model's ``MjData``).

    Raises:
        ValueError: ``keep`` is not in (0, 1].
    """
    keep = check_keep(keep)
    out = copy.deepcopy(model)
    if keep == 1.0:
        return out
    for i in range(out.nmesh):
        fa, fn = int(out.mesh_faceadr[i]), int(out.mesh_facenum[i])
        if fn <= min_faces:
            continue
        va, vn = int(out.mesh_vertadr[i]), int(out.mesh_vertnum[i])
        verts = np.ascontiguousarray(out.mesh_vert[va:va + vn], np.float32)
        faces = np.ascontiguousarray(out.mesh_face[fa:fa + fn], np.int32)
        pts, tris, normals = _decimate(verts.tobytes(), faces.tobytes(), keep)
        nv, nf = len(pts), len(tris)
        na, nn = int(out.mesh_normaladr[i]), int(out.mesh_normalnum[i])
        if nv > vn or nf > fn or nv > nn:  # never: decimation only removes; guards the in-place writes
            raise RuntimeError(f"mesh {i}: decimation grew it ({vn}->{nv} vertices, {fn}->{nf} faces)")
        out.mesh_vert[va:va + nv] = pts
        out.mesh_vertnum[i] = nv
        out.mesh_face[fa:fa + nf] = tris
        out.mesh_facenum[i] = nf
        out.mesh_normal[na:na + nv] = normals
        out.mesh_normalnum[i] = nv
        out.mesh_facenormal[fa:fa + nf] = tris  # one normal per vertex, same indices
        if out.mesh_texcoordnum[i] > 0:  # decimation has no texture coordinates to give: render untextured
            out.mesh_texcoordnum[i] = 0
            out.mesh_texcoordadr[i] = -1
    return out


@lru_cache(maxsize=256)
def _decimate(vert_bytes: bytes, face_bytes: bytes, keep: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(vertices, faces, unit vertex normals) of one mesh decimated to ``keep`` of its faces; cached by bytes."""
    verts = np.frombuffer(vert_bytes, np.float32).reshape(-1, 3).astype(np.float64)
    faces = np.frombuffer(face_bytes, np.int32).reshape(-1, 3).astype(np.int64)
    pts, tris = fast_simplification.simplify(verts, faces, target_reduction=1.0 - keep)
    pts, tris = np.asarray(pts, np.float64), np.asarray(tris, np.int64)
    face_normals = np.cross(pts[tris[:, 1]] - pts[tris[:, 0]], pts[tris[:, 2]] - pts[tris[:, 0]])
    normals = np.zeros_like(pts)
    for k in range(3):  # area-weighted: the cross product's length is twice the face's area
        np.add.at(normals, tris[:, k], face_normals)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    return pts.astype(np.float32), tris.astype(np.int32), normals.astype(np.float32)


def mesh_digest(model: Any) -> str:
    """sha256 of the model's visual-mesh arrays as rendered (vertices, faces, normals, counts): tests and
    benchmarks use it to show two processes simplified the same meshes to the same bytes.

    Args:
        model: a ``mujoco.MjModel``.

    Returns:
        The hex digest.
    """
    h = hashlib.sha256()
    for i in range(model.nmesh):
        va, vn = int(model.mesh_vertadr[i]), int(model.mesh_vertnum[i])
        fa, fn = int(model.mesh_faceadr[i]), int(model.mesh_facenum[i])
        na, nn = int(model.mesh_normaladr[i]), int(model.mesh_normalnum[i])
        for arr in (model.mesh_vert[va:va + vn], model.mesh_face[fa:fa + fn], model.mesh_normal[na:na + nn]):
            h.update(np.ascontiguousarray(arr).tobytes())
    return h.hexdigest()


def triangle_count(model: Any) -> int:
    """The model's mesh triangles, all meshes together.

    Args:
        model: a ``mujoco.MjModel``.

    Returns:
        The count.
    """
    return int(np.asarray(model.mesh_facenum).sum())
