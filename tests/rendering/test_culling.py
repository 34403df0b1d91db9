"""Frustum culling: the same frame bytes as drawing every geom, and the culling itself is real."""

from __future__ import annotations

from types import SimpleNamespace

import mujoco
import numpy as np
import pytest

from rewarding_dino_gym.rendering.culling import CULL_ENV, NONE, SceneGeoms, _outside, bounding_radii
from rewarding_dino_gym.rendering.meshes import simplified_model
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer, _get_renderer
from rewarding_dino_gym.rendering.spec import METAWORLD_CAMERAS, RenderSpec
from rewarding_dino_gym.tasks.factory import make_metaworld_env


@pytest.mark.parametrize(("task", "keep"), [("window-close-v3", 0.2), ("drawer-open-v3", 1.0)])
def test_culled_frames_equal_unculled_on_every_camera(task: str, keep: float) -> None:
    env = make_metaworld_env(task, seed=0)
    env.reset()
    spec = RenderSpec(cameras=METAWORLD_CAMERAS, width=48, height=40, mesh_keep=keep)  # not square: aspect used
    culled, reference = MultiViewRenderer(spec, cull=True), MultiViewRenderer(spec, cull=False)
    rng = np.random.default_rng(0)
    for _ in range(12):
        env.step(rng.uniform(-1, 1, 4))
        for cam, a, b in zip(spec.cameras, culled.render(env), reference.render(env)):
            assert np.array_equal(a, b), cam


def test_the_gripper_view_culls_most_of_the_scene() -> None:
    env = make_metaworld_env("window-close-v3", seed=0)
    env.reset()
    spec = RenderSpec(cameras=("gripperPOV",), width=32, height=32, mesh_keep=0.2)
    MultiViewRenderer(spec, cull=True).render(env)
    entry = _get_renderer(env.unwrapped.model, 32, 32, True, 0.2)
    kinds = entry.geoms.kinds(int(entry.renderer.scene.ngeom))[0]
    assert (kinds == NONE).sum() >= 0.4 * len(kinds)  # measured: 26 of 44 geoms lie behind or beside the camera


def test_scene_geom_views_match_the_bindings() -> None:
    env = make_metaworld_env("window-close-v3", seed=0)
    env.reset()
    entry = _get_renderer(env.unwrapped.model, 32, 32, True, 1.0)
    r = entry.renderer
    r.update_scene(env.unwrapped.data, camera="corner")
    n = int(r.scene.ngeom)
    kind, objtype, objid = entry.geoms.kinds(n)
    for i in range(n):
        g = r.scene.geoms[i]
        assert (kind[i], objtype[i], objid[i]) == (g.type, g.objtype, g.objid)
        assert np.array_equal(entry.geoms.positions(n)[i], g.pos)
    assert isinstance(SceneGeoms(r.scene), SceneGeoms)


def test_scene_geom_views_do_not_depend_on_the_new_scenes_uninitialised_memory() -> None:
    """A new scene's geoms hold whatever its memory held: a NaN position there once turned culling off at random
    (the layout check compared it with itself)."""
    model = make_metaworld_env("window-close-v3").unwrapped.model
    scene = mujoco.MjvScene(model, maxgeom=100)
    scene.geoms[0].pos[:] = np.nan
    scene.geoms[0].type = -1
    geoms = SceneGeoms(scene)
    assert tuple(geoms.positions(1)[0]) == tuple(scene.geoms[0].pos)


def test_bounding_radii_cover_every_simplified_vertex_and_never_cull_planes() -> None:
    model = simplified_model(make_metaworld_env("window-close-v3").unwrapped.model, 0.2)
    geom, site = bounding_radii(model)
    for g in np.flatnonzero(model.geom_type == int(mujoco.mjtGeom.mjGEOM_MESH)):
        m = model.geom_dataid[g]
        v = model.mesh_vert[model.mesh_vertadr[m]:model.mesh_vertadr[m] + model.mesh_vertnum[m]]
        assert np.linalg.norm(v, axis=1).max() < geom[g]
    assert np.isinf(geom[model.geom_type == int(mujoco.mjtGeom.mjGEOM_PLANE)]).all()
    assert (site >= model.site_size[:, 0]).all()


def test_outside_keeps_spheres_that_touch_the_frustum() -> None:
    # eye at the origin looking down +x, 90 degree field of view: the frustum is |y|, |z| <= x, 0.1 <= x <= 10
    cam = SimpleNamespace(forward=(1.0, 0, 0), up=(0, 0, 1.0), pos=(0, 0, 0), frustum_near=0.1, frustum_far=10.0,
                          frustum_width=0.0, frustum_bottom=-0.1, frustum_top=0.1, frustum_center=0.0)
    centres = np.array([[5, 0, 0], [-1, 0, 0], [5, 6, 0], [5, 0, -6], [12, 0, 0], [5, 5.5, 0], [10.5, 0, 0]], float)
    radius = np.array([0.1, 0.5, 0.5, 0.5, 1.0, 0.5, 1.0])
    # inside; behind the eye; beside; below; beyond far; straddling the side plane; straddling the far plane
    assert _outside(centres, radius, cam, aspect=1.0).tolist() == [False, True, True, True, True, False, False]
    # a wide viewport widens the horizontal extent only (as mjr_render's halfwidth does)
    assert not _outside(np.array([[5, 7, 0]]), np.array([0.1]), cam, aspect=2.0)[0]
    assert _outside(np.array([[5, 0, 7]]), np.array([0.1]), cam, aspect=2.0)[0]


def test_the_environment_switch_turns_culling_off(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(CULL_ENV, "0")
    assert not MultiViewRenderer(RenderSpec()).cull
    monkeypatch.delenv(CULL_ENV)
    assert MultiViewRenderer(RenderSpec()).cull
