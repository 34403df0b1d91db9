"""Batched vector shaping equals N single-env wrappers, with one encoder pass per VecEnv step."""

from __future__ import annotations

import numpy as np
import pytest

from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper
from rewarding_dino_gym.shaping.sb3 import PBRSVecEnvWrapper
from tests.fake_envs import PointMassEnv
from tests.tolerances import assert_float32_close

N, STEPS, MAX = 3, 11, 4


@pytest.fixture()
def model(noisy_model):
    return noisy_model


def test_batched_equals_single_env_wrappers(model):
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (STEPS, N, 2)).astype(np.float32)
    venv = PBRSVecEnvWrapper.from_env_fns(lambda: PointMassEnv(max_steps=MAX), N, model, "reach the green ball",
                               gamma=0.9, seed=10)
    calls = model.image_encoder.calls
    venv.reset()
    assert model.image_encoder.calls == calls + 1
    vec_rewards, vec_phi, vec_dones = [], [], []
    for t in range(STEPS):
        venv.step_async(actions[t])
        _, r, d, infos = venv.step_wait()
        vec_rewards.append(r)
        vec_phi.append([i["rdino/potential"] for i in infos])
        vec_dones.append(d)
        assert "rdino/frames" not in infos[0]
    assert model.image_encoder.calls == calls + 1 + STEPS  # one pass per VecEnv step for all sub-envs

    singles = [PBRSRewardWrapper(PointMassEnv(max_steps=MAX), model, prompt="reach the green ball", gamma=0.9)
               for _ in range(N)]
    for i, env in enumerate(singles):
        env.reset(seed=10 + i)
    for t in range(STEPS):
        for i, env in enumerate(singles):
            _, r, term, trunc, info = env.step(actions[t, i])
            # batch N vs batch 1 in float32 (tests/tolerances.py); a reward carries two potentials: 1 + gamma
            assert_float32_close(r, vec_rewards[t][i], terms=1.9, msg=f"reward at (t={t}, env {i})")
            assert_float32_close(info["rdino/potential"], vec_phi[t][i], msg=f"potential at (t={t}, env {i})")
            assert (term or trunc) == vec_dones[t][i]
            if term or trunc:
                env.reset()  # as the VecEnv auto-resets (no new seed)
    assert any(d.any() for d in vec_dones)  # episodes ended and auto-reset within the run


def test_vec_prompt_change_and_missing_frames(model):
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rewarding_dino_gym.shaping.sb3 import PBRSVecEnvWrapper

    venv = PBRSVecEnvWrapper.from_env_fns(lambda: PointMassEnv(max_steps=MAX), 2, model, "reach the green ball")
    venv.reset()
    calls = model.image_encoder.calls
    venv.set_prompt("go home")
    assert model.image_encoder.calls == calls
    bare = PBRSVecEnvWrapper(DummyVecEnv([lambda: PointMassEnv()]), model, "reach")
    with pytest.raises(RuntimeError, match="wrap each sub-env in RenderViews"):
        bare.reset()


def test_callable_base_reward_sees_the_reached_state_not_the_reset_one(model):
    seen = []

    def base(obs, reward, info):
        seen.append(np.array(obs))
        return 0.0

    venv = PBRSVecEnvWrapper.from_env_fns(lambda: PointMassEnv(max_steps=2), 1, model, "reach", base_reward=base,
                                          seed=0)
    venv.reset()
    for _ in range(2):
        venv.step_async(np.array([[1.0, 1.0]], np.float32))
        obs, _, dones, infos = venv.step_wait()
    assert dones[0]
    np.testing.assert_array_equal(seen[-1], infos[0]["terminal_observation"])
    assert not np.array_equal(seen[-1], obs[0])  # obs[0] is already the next episode's reset observation


def test_vec_non_finite_potential_is_a_clear_error(model):
    venv = PBRSVecEnvWrapper.from_env_fns(lambda: PointMassEnv(max_steps=4), 2, model, "reach")
    venv.reset()
    venv.potential.offset = float("nan")
    venv.step_async(np.zeros((2, 2), np.float32))
    with pytest.raises(ValueError, match=r"not finite.*sub-env\(s\) \[0, 1\]"):
        venv.step_wait()


def test_subproc_shaping_equals_dummy_and_sends_each_frame_once(model):
    from stable_baselines3.common.vec_env import SubprocVecEnv

    from rewarding_dino_gym.shaping.sb3 import FRAMES_KEY

    rng = np.random.default_rng(1)
    actions = rng.uniform(-1, 1, (9, 2, 2)).astype(np.float32)
    runs = {}
    for cls in ("dummy", "subproc"):
        kw = {"vec_env_cls": SubprocVecEnv} if cls == "subproc" else {}
        venv = PBRSVecEnvWrapper.from_env_fns(lambda: PointMassEnv(max_steps=MAX), 2, model, "reach the green ball",
                                              gamma=0.9, seed=3, **kw)
        venv.reset()
        rewards, resent = [], 0
        for t in range(len(actions)):
            venv.step_async(actions[t])
            _, r, dones, _ = venv.step_wait()
            rewards.append(r)
            resent += sum(FRAMES_KEY in venv.unwrapped.reset_infos[i] for i in np.flatnonzero(~dones))
        venv.close()
        runs[cls] = (np.array(rewards), resent)
    assert_float32_close(runs["subproc"][0], runs["dummy"][0], terms=1.9)  # across auto-resets (MAX = 4)
    assert runs["subproc"][1] == 0 and runs["dummy"][1] == 0  # a reset's frames are not sent again
