"""Multi-view rendering: any MuJoCo env, upright corner cameras, jitter, blank-frame guard, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from rewarding_dino_gym.rendering.renderer import BlankFrameError, MultiViewRenderer
from rewarding_dino_gym.rendering.spec import RenderSpec
from tests.fake_envs import PointMassEnv


def test_renders_named_cameras_of_any_mujoco_env():
    env = PointMassEnv()
    env.reset(seed=0)
    r = MultiViewRenderer(RenderSpec(cameras=("gripperPOV", "corner"), width=32, height=48, rotate180=()))
    frames = r.render(env)
    assert [f.shape for f in frames] == [(48, 32, 3), (48, 32, 3)] and frames[0].dtype == np.uint8
    assert not np.array_equal(frames[0], frames[1])
    env.step(np.ones(2))
    assert not np.array_equal(r.render(env)[0], frames[0])  # the gripper camera moves with the hand


def test_rotate180_turns_frames():
    env = PointMassEnv()
    env.reset(seed=0)
    plain = MultiViewRenderer(RenderSpec(cameras=("corner",), width=32, height=32, rotate180=())).render(env)[0]
    turned = MultiViewRenderer(RenderSpec(cameras=("corner",), width=32, height=32)).render(env)[0]
    np.testing.assert_array_equal(turned, plain[::-1, ::-1])


def test_blank_frame_guard_fires():
    env = PointMassEnv()
    env.reset(seed=0)
    # "void" looks down, away from the scene below the floor: a constant frame, as in the multi-renderer bug.
    with pytest.raises(BlankFrameError, match="constant frame"):
        MultiViewRenderer(RenderSpec(cameras=("void",), width=32, height=32)).render(env)


def test_gripper_jitter_is_bounded_and_does_not_accumulate():
    env = PointMassEnv()
    env.reset(seed=0)
    spec = RenderSpec(cameras=("gripperPOV",), width=32, height=32, jitter_pos=0.02, jitter_rot_deg=5.0)
    r = MultiViewRenderer(spec)
    cam = 3  # gripperPOV is the 4th camera in the XML
    pos0 = env.model.cam_pos[cam].copy()
    rng = np.random.default_rng(0)
    for _ in range(20):
        j = r.jitter_gripper_camera(env, rng)
        assert np.all(np.abs(j[:3]) <= 0.02) and np.all(np.abs(j[3:]) <= 5.0)
        np.testing.assert_allclose(env.model.cam_pos[cam], pos0 + j[:3], atol=1e-6)


def test_unknown_camera_and_non_mujoco_env():
    env = PointMassEnv()
    env.reset(seed=0)
    with pytest.raises(ValueError, match="unknown camera.*'nope'"):
        MultiViewRenderer(RenderSpec(cameras=("nope",), width=32, height=32)).check_cameras(env)
    import gymnasium as gym

    with pytest.raises(TypeError, match="not a MuJoCo env"):
        MultiViewRenderer(RenderSpec(width=32, height=32)).render(gym.make("CartPole-v1"))


def test_mesh_keep_is_recorded_checked_and_back_compatible():
    from rewarding_dino_gym.rendering.spec import RenderSpec

    assert "mesh_keep" not in RenderSpec().to_dict()  # records from before the field stay byte-equal
    spec = RenderSpec(mesh_keep=0.2)
    assert RenderSpec(**spec.to_dict()).mesh_keep == 0.2 and spec.nominal().mesh_keep == 0.2
    assert RenderSpec().pixels_match(spec) == ["mesh_keep"]
    for bad in (0.0, 1.5, -1):
        with pytest.raises(ValueError, match="mesh_keep must be in"):
            RenderSpec(mesh_keep=bad)


DIGEST = ("from rewarding_dino_gym.tasks.factory import make_metaworld_env; "
          "from rewarding_dino_gym.rendering.meshes import "
          "mesh_digest, simplified_model; print(mesh_digest(simplified_model(make_metaworld_env('window-close-v3')"
          ".unwrapped.model, 0.2)))")


def test_simplified_meshes_render_close_to_full_and_are_deterministic():
    import subprocess
    import sys

    from rewarding_dino_gym.rendering.meshes import mesh_digest, simplified_model, triangle_count
    from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
    from rewarding_dino_gym.rendering.spec import RenderSpec
    from rewarding_dino_gym.tasks.factory import make_metaworld_env

    env = make_metaworld_env("window-close-v3", seed=0)
    env.reset(seed=0)
    model = env.unwrapped.model
    light = simplified_model(model, 0.2)
    assert triangle_count(light) < 0.25 * triangle_count(model)
    assert (light.mesh_vertnum <= model.mesh_vertnum).all() and light.ngeom == model.ngeom
    cams = ("gripperPOV", "corner")
    full = MultiViewRenderer(RenderSpec(cameras=cams, width=64, height=64)).render(env)
    simple = MultiViewRenderer(RenderSpec(cameras=cams, width=64, height=64, mesh_keep=0.2)).render(env)
    diffs = [np.abs(a.astype(int) - b).mean() for a, b in zip(full, simple)]
    assert max(diffs) > 0 and all(d < 8 for d in diffs), diffs  # other pixels (the arm), the same scene
    # the render copy follows what the env changes in its model at run time (a recoloured geom)
    geom = int(np.flatnonzero(model.geom_group == 1)[0])
    before = model.geom_rgba[geom].copy()
    model.geom_rgba[geom] = (0, 1, 0, 1)
    recoloured = MultiViewRenderer(RenderSpec(cameras=cams, width=64, height=64, mesh_keep=0.2)).render(env)
    model.geom_rgba[geom] = before
    assert any((a != b).any() for a, b in zip(simple, recoloured))
    # the same bytes in another process
    out = subprocess.run([sys.executable, "-c", DIGEST], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split()[-1] == mesh_digest(light)
    env.close()


def test_virtual_cameras_render_envs_without_named_ones_and_are_recorded():
    from rewarding_dino_gym.rendering.spec import VirtualCamera

    env = PointMassEnv()
    env.reset(seed=0)
    spec = RenderSpec(cameras=("gripperPOV", "front", "follow"), width=32, height=32, rotate180=(),
                      virtual_cameras={"front": VirtualCamera(lookat=(0, 0, 0), distance=2.0, azimuth=90,
                                                              elevation=-30),
                                       "follow": {"distance": 1.0, "elevation": -60, "track_body": "hand"}})
    r = MultiViewRenderer(spec)
    r.check_cameras(env)
    first = r.render(env)
    assert [f.shape for f in first] == [(32, 32, 3)] * 3 and not np.array_equal(first[1], first[2])
    np.testing.assert_array_equal(MultiViewRenderer(spec).render(env)[1], first[1])  # deterministic
    moved = RenderSpec(**{**spec.to_dict(), "virtual_cameras": {"front": {"lookat": (0.5, 0, 0), "distance": 2.0},
                                                                  "follow": spec.virtual_cameras["follow"]}})
    assert not np.array_equal(MultiViewRenderer(moved).render(env)[1], first[1])
    for _ in range(5):
        env.step(np.ones(2))
    after = r.render(env)
    assert not np.array_equal(after[2], first[2])  # the tracking camera follows the hand
    # recorded like every pixel setting: round trip, compared by pixels_match, omitted when empty
    assert RenderSpec(**spec.to_dict()) == spec and spec.pixels_match(moved) == ["virtual_cameras"]
    assert "virtual_cameras" not in RenderSpec().to_dict()
    bad = RenderSpec(cameras=("x",), virtual_cameras={"x": {"track_body": "nope"}})
    with pytest.raises(ValueError, match="track_body 'nope' is not a body"):
        MultiViewRenderer(bad).check_cameras(env)
    with pytest.raises(ValueError, match="virtual_cameras"):
        MultiViewRenderer(RenderSpec(cameras=("missing",))).check_cameras(env)
    jittered = RenderSpec(cameras=("front",), gripper_camera="front", jitter_pos=0.01,
                          virtual_cameras={"front": VirtualCamera()})
    with pytest.raises(ValueError, match="virtual camera"):
        MultiViewRenderer(jittered).jitter_gripper_camera(env, np.random.default_rng(0))


def test_a_body_fixed_virtual_camera_equals_the_named_camera_it_copies():
    """The fake env's gripperPOV is a camera at (0, 0, 0.3) in the hand's frame looking down its -z: a virtual
    camera fixed to "hand" at that pose renders the same pixels, before and after the hand moves."""
    from rewarding_dino_gym.rendering.spec import VirtualCamera

    env = PointMassEnv()
    env.reset(seed=0)
    spec = RenderSpec(cameras=("gripperPOV", "hand_cam"), width=32, height=32, rotate180=(),
                      virtual_cameras={"hand_cam": VirtualCamera(body="hand", body_pos=(0, 0, 0.3))})
    r = MultiViewRenderer(spec)
    for _ in range(2):
        named, virtual = r.render(env)
        np.testing.assert_array_equal(virtual, named)  # same pose, same headlight: the same pixels
        env.step(np.ones(2))
    tilted = RenderSpec(**{**spec.to_dict(), "virtual_cameras": {
        "hand_cam": {"body": "hand", "body_pos": (0, 0, 0.3), "body_quat": (0.966, 0.259, 0, 0)}}})
    assert not np.array_equal(MultiViewRenderer(tilted).render(env)[1], r.render(env)[1])
    assert RenderSpec(**tilted.to_dict()) == tilted
    with pytest.raises(ValueError, match="not both"):
        VirtualCamera(body="hand", track_body="hand")
