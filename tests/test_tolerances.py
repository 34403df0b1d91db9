"""The float32 tolerance of the batched-vs-single equality tests lets rounding through and catches real bugs."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from rewarding_dino_gym.shaping.gym_vector import PBRSVectorWrapper
from tests.shaping.test_vector import PROMPT, point_mass, vector_and_single_runs
from tests.tolerances import FLOAT32_REL, assert_float32_close, float32_tol

BUG = 1e-3  # the smallest error a wrong frame, sub-env order or stale potential must show to count as caught


def test_the_tolerance_passes_float32_reordering_and_fails_at_a_bug_sized_error():
    rng = np.random.default_rng(0)
    phi = rng.uniform(0, 1, 64).astype(np.float32)
    reordered = (phi.astype(np.float64) + rng.choice([-1, 1], 64) * 1.04e-5)  # the AVX2-only CPU's measured error
    assert_float32_close(reordered, phi)
    assert float32_tol(0.6) == FLOAT32_REL and float32_tol(3.0) == pytest.approx(3 * FLOAT32_REL)
    with pytest.raises(AssertionError, match=r"at \(5,\)"):
        assert_float32_close(np.where(np.arange(64) == 5, phi + BUG, phi), phi)
    with pytest.raises(AssertionError, match="shapes differ"):
        assert_float32_close(phi[:3], phi)


def _caught(actual, expected, **kw) -> float:
    """The largest error of a buggy comparison, after checking that the equality assertion rejects it."""
    with pytest.raises(AssertionError):
        assert_float32_close(actual, expected, **kw)
    return float(np.abs(np.asarray(actual) - np.asarray(expected)).max())


def test_wrong_order_and_stale_potentials_are_caught(noisy_model):
    run = vector_and_single_runs(noisy_model, AutoresetMode.SAME_STEP, "sync")
    assert_float32_close(run["vec_phi"], run["single_phi"])  # the right path passes
    # sub-envs paired with the wrong single env
    assert _caught(run["vec_phi"][:, ::-1], run["single_phi"]) >= BUG
    assert _caught(np.roll(run["vec_reward"], 1, axis=1), run["single_reward"], terms=1.9) >= BUG
    # a stale potential: the state before the step (the previous row), not the state reached
    assert _caught(run["vec_phi"][1:], run["single_phi"][:-1]) >= BUG
    stale_shaping = 0.9 * run["single_phi"][:-1] - run["single_phi"][:-1]  # gamma * phi(s) - phi(s): phi' never updated
    assert _caught(stale_shaping, run["single_shaping"][1:], terms=1.9) >= BUG


def test_a_wrong_frame_is_caught(noisy_model):
    envs = PBRSVectorWrapper.from_env_fns([point_mass] * 2, noisy_model, PROMPT, autoreset_mode=AutoresetMode.SAME_STEP)
    envs.reset(seed=0)
    for _ in range(2):
        envs.step(np.random.default_rng(1).uniform(-1, 1, (2, 2)).astype(np.float32))
    frames = [envs.potential.frames(e) for e in envs.env.envs]
    right = envs.potential.from_frames(frames)
    assert_float32_close(right, envs._phi)
    swapped_views = envs.potential.from_frames([f[::-1] for f in frames])  # gripper frame where the scene's goes
    other_env = envs.potential.from_frames([frames[1], frames[1]])  # sub-env 0 scored on sub-env 1's frames
    assert _caught(swapped_views, right) >= BUG
    assert _caught(other_env, right) >= BUG
    envs.close()
