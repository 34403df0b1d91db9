"""The gymnasium VectorWrapper equals N single-env wrappers across auto-resets, both autoreset modes, Sync and Async."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

from rewarding_dino_gym.shaping.gym_vector import PBRSVectorWrapper
from rewarding_dino_gym.shaping.overlap import DEFAULT_OVERLAP_GROUPS, groups_of
from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper
from tests.fake_envs import PointMassEnv
from tests.tolerances import assert_float32_close

N, STEPS, MAX, PROMPT = 3, 11, 4, "reach the green ball"


def point_mass():
    return PointMassEnv(max_steps=MAX)


@pytest.fixture()
def model(noisy_model):
    return noisy_model


def vector_and_single_runs(model, mode, vectorization, steps: int = STEPS,
                           overlap_groups: int | None = None) -> dict[str, np.ndarray]:
    """The same actions through the vector wrapper and through N single-env wrappers, step by step.

    Returns ``(steps, N)`` arrays: ``vec_*`` and ``single_*`` for ``reward``, ``phi`` (the potential of the state
    reached, or of the new episode's reset state where the vector env reset) and ``shaping``. Asserts on the way
    what must be exact: one encoder pass per vector step (per sub-env group where the async step overlaps), the
    episode boundaries, the env's own reward.
    """
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, N, 2)).astype(np.float32)
    envs = PBRSVectorWrapper.from_env_fns([point_mass] * N, model, PROMPT, gamma=0.9, base_reward="env",
                                  vectorization=vectorization, autoreset_mode=mode, overlap_groups=overlap_groups)
    passes = len(groups_of(N, envs.overlap_groups))
    assert passes == min(N, overlap_groups or DEFAULT_OVERLAP_GROUPS)
    calls = model.image_encoder.calls
    envs.reset(seed=10)
    singles = [PBRSRewardWrapper(point_mass(), model, prompt=PROMPT, gamma=0.9, base_reward="env") for _ in range(N)]
    for i, env in enumerate(singles):
        env.reset(seed=10 + i)
    calls_after_reset = model.image_encoder.calls
    out = {k: np.zeros((steps, N)) for k in ("vec_reward", "vec_phi", "vec_shaping", "single_reward",
                                             "single_phi", "single_shaping")}
    pending = np.zeros(N, bool)  # NEXT_STEP: the single env must reset where the vector env's step resets
    ended = 0
    for t in range(steps):
        before = model.image_encoder.calls
        _, rewards, term, trunc, info = envs.step(actions[t])
        assert model.image_encoder.calls == before + passes  # one pass per group: every sub-env (and final frames)
        assert "rdino/frames" not in info and "rdino/frames" not in info.get("final_info", {})
        out["vec_reward"][t], out["vec_phi"][t] = rewards, info["rdino/potential"]
        out["vec_shaping"][t] = info["rdino/shaping"]
        for i, env in enumerate(singles):
            if pending[i]:
                _, reset_info = env.reset()
                assert rewards[i] == 0.0 and info["rdino/shaping"][i] == 0.0 and not (term[i] or trunc[i])
                out["single_phi"][t, i] = reset_info["rdino/potential"]  # single reward and shaping stay 0
                pending[i] = False
                continue
            _, r, te, tr, single_info = env.step(actions[t, i])
            out["single_reward"][t, i], out["single_phi"][t, i] = r, single_info["rdino/potential"]
            out["single_shaping"][t, i] = single_info["rdino/shaping"]
            assert info["original_env_rew"][i] == pytest.approx(single_info["original_env_rew"], abs=1e-6)
            assert (te, tr) == (bool(term[i]), bool(trunc[i]))
            if te or tr:
                ended += 1
                if mode == AutoresetMode.SAME_STEP:
                    env.reset()
                else:
                    pending[i] = True
    assert ended >= N  # every sub-env finished an episode and restarted within the run
    assert calls_after_reset - calls == 1 + N  # vector reset: one pass; the singles: one each
    envs.close()
    return out


@pytest.mark.parametrize("vectorization", ["sync", "async", "async-overlap"])
@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_wrapper_equals_single_env_wrappers(model, mode, vectorization):
    # async-overlap: sub-envs step in 2 groups, the first group's frames encoded while the second steps
    run = vector_and_single_runs(model, mode, vectorization.split("-")[0],
                                 overlap_groups=2 if vectorization.endswith("overlap") else None)
    # float32 potentials of batch N vs batch 1: equal up to float32 reordering (tests/tolerances.py); a reward and
    # a shaping term carry two potentials (gamma * phi' - phi), so 1 + gamma of that
    assert_float32_close(run["vec_phi"], run["single_phi"], msg="potential")
    assert_float32_close(run["vec_reward"], run["single_reward"], terms=1.9, msg="reward")
    assert_float32_close(run["vec_shaping"], run["single_shaping"], terms=1.9, msg="shaping")


def test_vector_wrapper_needs_rendered_frames_and_a_supported_mode(model):
    from gymnasium.vector import SyncVectorEnv

    bare = PBRSVectorWrapper(SyncVectorEnv([point_mass] * 2), model, PROMPT)
    with pytest.raises(RuntimeError, match="wrap each sub-env in"):
        bare.reset(seed=0)
    with pytest.raises(ValueError, match="autoreset_mode"):
        PBRSVectorWrapper(SyncVectorEnv([point_mass] * 2, autoreset_mode=AutoresetMode.DISABLED), model, PROMPT)
    with pytest.raises(ValueError, match="gamma"):
        PBRSVectorWrapper.from_env_fns([point_mass] * 2, model, PROMPT, gamma=1.5)


def test_prompt_change_rescores_current_states_without_the_encoder(model):
    envs = PBRSVectorWrapper.from_env_fns([point_mass] * 2, model, PROMPT, base_reward="env",
                                  autoreset_mode=AutoresetMode.SAME_STEP)
    envs.reset(seed=0)
    for _ in range(MAX):  # past an auto-reset: the cached rows hold final frames first, current states last
        _, _, _, _, info = envs.step(np.zeros((2, 2), np.float32))
    calls = model.image_encoder.calls
    envs.set_prompt("push the red box")
    assert model.image_encoder.calls == calls
    direct = envs.potential.from_frames([envs.potential.frames(e) for e in envs.env.envs])
    assert_float32_close(envs._phi, direct)  # the same batch and rows: float32 reordering at most
