"""Multi-view rendering: any MuJoCo env, upright corner cameras, jitter, blank-frame guard, clear errors."""

from __future__ import annotations

import numpy as np
import pytest

from rewarding_dino_gym.render import BlankFrameError, MultiViewRenderer, RenderSpec

from .fake_envs import PointMassEnv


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
