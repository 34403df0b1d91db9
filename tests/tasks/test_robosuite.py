"""robosuite tasks through the task interface (extra ``[robosuite]``; skipped where it is not installed)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("robosuite", reason="robosuite is an optional extra: pip install -e '.[robosuite]'")

from rewarding_dino_gym.rendering.renderer import MultiViewRenderer, RenderSpec  # noqa: E402
from rewarding_dino_gym.tasks.robosuite_envs import CAMERAS, RobosuiteEnv, expert, obs_slices, task_spec  # noqa: E402
from rewarding_dino_gym.tasks.spec import TaskSpec  # noqa: E402

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def lift():
    env = RobosuiteEnv("Lift", seed=0, horizon=80)
    yield env
    env.close()


@pytest.mark.parametrize("task", ["Lift", "Stack"])
def test_task_files_are_the_specs(task):
    """examples/robosuite/*.json are what task_spec() says (rdino collect --task-files reads them)."""
    path = ROOT / "examples" / "robosuite" / f"{task.lower()}.json"
    assert TaskSpec.from_file(path) == task_spec(task)


def test_seeded_reset_fixes_the_layout_and_leaves_numpy_alone(lift):
    np.random.seed(123)
    before = np.random.get_state()[1].copy()
    a = lift.reset(seed=5)[0]
    assert np.array_equal(np.random.get_state()[1], before)  # robosuite's global-RNG draws are undone
    b = lift.reset(seed=5)[0]
    c = lift.reset(seed=6)[0]
    s = obs_slices("Lift")["cube_pos"]
    assert np.array_equal(a, b) and not np.allclose(a[s], c[s])
    assert lift.observation_space.contains(a) and a.dtype == np.float32


def test_lift_expert_solves_from_the_observation(lift):
    successes = 0
    for ep in range(3):
        obs, info = lift.reset(seed=ep)
        policy = expert("Lift")
        assert not info["success"]
        for _ in range(80):
            obs, reward, terminated, truncated, info = lift.step(policy.get_action(obs))
            if truncated:
                break
        successes += info["success"]
    assert successes == 3


def test_cameras_render_the_gripper_and_scene_views(lift):
    lift.reset(seed=0)
    spec = RenderSpec(cameras=CAMERAS, width=32, height=32, rotate180=(), gripper_camera=CAMERAS[0])
    renderer = MultiViewRenderer(spec)
    renderer.check_cameras(lift)
    hand, scene = renderer.render(lift)
    assert hand.shape == scene.shape == (32, 32, 3) and hand.std() > 5 and scene.std() > 5
    jitter = renderer.jitter_gripper_camera(lift, np.random.default_rng(0))
    assert jitter.shape == (6,)


def test_spec_env_passes_the_checkers():
    from gymnasium.utils.env_checker import check_env

    env = task_spec("Lift", horizon=20).make_env(seed=0)
    check_env(env.unwrapped, skip_render_check=True)
    assert json.dumps(task_spec("Stack").to_dict())  # JSON-able, as datasets and heads record it
