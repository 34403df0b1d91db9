"""The overlapped AsyncVectorEnv step returns what AsyncVectorEnv.step does, and encodes exactly its frames."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AsyncVectorEnv, AutoresetMode, SyncVectorEnv

from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.shaping.overlap import can_overlap, default_overlap, groups_of, overlapped_step
from rewarding_dino_gym.shaping.pbrs import FRAMES_KEY, RenderViews
from tests.fake_envs import PointMassEnv

N, STEPS, SPEC = 3, 9, RenderSpec(cameras=("corner", "topview"), width=16, height=16)


def point_mass() -> gym.Env:
    return RenderViews(PointMassEnv(max_steps=3), SPEC)


class FailsOnThirdStep(gym.Wrapper):
    def __init__(self) -> None:
        super().__init__(point_mass())
        self.t = 0

    def step(self, action):
        self.t += 1
        if self.t == 3:
            raise ArithmeticError("sub-env failed on purpose")
        return self.env.step(action)


def frames_as_tokens(sets: list[list[np.ndarray]]) -> torch.Tensor:
    """An 'encoder' that returns the frames themselves, so the test sees which frames went where."""
    return torch.from_numpy(np.stack([np.stack(s) for s in sets]).astype(np.float32))


def stacked(frames) -> np.ndarray:
    return np.stack([np.stack(f) for f in frames]).astype(np.float32)


# SAME_STEP: the reached states' frames too; NEXT_STEP is covered through the wrapper (tests/shaping/test_vector.py)
@pytest.mark.parametrize(("mode", "groups"), [(AutoresetMode.SAME_STEP, 2)])
def test_overlapped_step_equals_async_vector_env_step(mode, groups):
    plain = AsyncVectorEnv([point_mass] * N, autoreset_mode=mode, context="spawn")
    grouped = AsyncVectorEnv([point_mass] * N, autoreset_mode=mode, context="spawn")
    plain.reset(seed=3)
    grouped.reset(seed=3)
    actions = np.random.default_rng(0).uniform(-1, 1, (STEPS, N, 2)).astype(np.float32)
    resets = 0
    for t in range(STEPS):
        obs, rew, term, trunc, info = plain.step(actions[t])
        (obs2, rew2, term2, trunc2, info2), current, final = overlapped_step(grouped, actions[t], frames_as_tokens,
                                                                             groups)
        for a, b in ((obs, obs2), (rew, rew2), (term, term2), (trunc, trunc2)):
            assert np.array_equal(a, b)
        assert np.array_equal(current.numpy(), stacked(info[FRAMES_KEY]))  # every sub-env's current frames
        ended = np.flatnonzero(term | trunc) if mode == AutoresetMode.SAME_STEP else []
        assert sorted(final) == [int(i) for i in ended]
        for i in ended:  # SAME_STEP: the reached state's frames, from final_info
            assert np.array_equal(final[int(i)].numpy()[0], np.stack(info["final_info"][FRAMES_KEY][i]))
        resets += len(ended)
        # the infos agree key by key once the frames are left out (they never enter the overlapped step's info)
        info.pop(FRAMES_KEY), info.pop(f"_{FRAMES_KEY}")
        if "final_info" in info:
            info["final_info"].pop(FRAMES_KEY), info["final_info"].pop(f"_{FRAMES_KEY}")
        assert _same(info, info2)
    assert resets >= N or mode == AutoresetMode.NEXT_STEP
    plain.close()
    grouped.close()


def _same(a, b) -> bool:
    """Equal infos: the same keys, arrays (object arrays element by element) equal."""
    if isinstance(a, dict):
        return isinstance(b, dict) and sorted(a) == sorted(b) and all(_same(a[k], b[k]) for k in a)
    a, b = np.asarray(a), np.asarray(b)
    if a.dtype == object:
        return a.shape == b.shape and all(_same(x, y) for x, y in zip(a.ravel(), b.ravel()))
    return np.array_equal(a, b)


def test_a_failing_sub_env_raises_its_own_error():
    envs = AsyncVectorEnv([point_mass, FailsOnThirdStep, point_mass], context="spawn")
    envs.reset(seed=0)
    zero = np.zeros((3, 2), np.float32)
    for _ in range(2):
        overlapped_step(envs, zero, frames_as_tokens, 2)
    with pytest.raises(ArithmeticError, match="on purpose"):
        overlapped_step(envs, zero, frames_as_tokens, 2)
    envs.close(terminate=True)


def test_overlap_groups_are_checked_and_only_gymnasium_async_is_driven():
    sync = SyncVectorEnv([point_mass] * 2)
    assert not can_overlap(sync) and default_overlap(sync, None) == 1
    with pytest.raises(ValueError, match="AsyncVectorEnv"):
        default_overlap(sync, 2)
    with pytest.raises(ValueError, match=">= 1"):
        default_overlap(sync, 0)
    assert [g.tolist() for g in groups_of(5, 2)] == [[0, 1, 2], [3, 4]]
    assert [g.tolist() for g in groups_of(3, 3)] == [[0], [1], [2]]
    assert [g.tolist() for g in groups_of(2, 4)] == [[0], [1]]


def test_an_encoder_failure_leaves_the_env_usable():
    envs = AsyncVectorEnv([point_mass] * 3, context="spawn")
    envs.reset(seed=0)
    zero = np.zeros((3, 2), np.float32)

    def broken(sets):
        raise MemoryError("encoder out of memory")

    with pytest.raises(MemoryError):
        overlapped_step(envs, zero, broken, 3)
    obs, *_ = envs.step(zero)  # every worker answered: the env steps on
    assert obs.shape == (3, 4)
    envs.close()
