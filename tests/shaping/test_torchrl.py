"""TorchRL: the shaping Transform equals the gymnasium wrapper on the same episodes and scores a batched env in
one encoder pass per step (SerialEnv and ParallelEnv)."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("torchrl", reason="the [torchrl] extra is not installed")

import torch  # noqa: E402

from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper  # noqa: E402
from tests.fake_envs import PointMassEnv  # noqa: E402

PROMPT, MAX = "reach the green ball", 4


class FixedStart(PointMassEnv):
    """Every episode starts where seed 0 puts it, so the TorchRL and the gymnasium runs see the same episodes."""

    def reset(self, *, seed=None, options=None):
        return super().reset(seed=0)


def fixed_start():
    return FixedStart(max_steps=MAX)


def run_torchrl(env, actions):
    from torchrl.envs.utils import step_mdp

    td = env.reset()
    rewards, original, calls = [], [], []
    model = env.transform.potential.model
    for t in range(len(actions)):
        before = model.image_encoder.calls
        td["action"] = torch.as_tensor(actions[t])
        td = env.step(td)
        calls.append(model.image_encoder.calls - before)
        rewards.append(td["next", "reward"].squeeze(-1).numpy().copy())
        original.append(td["next", "original_reward"].squeeze(-1).numpy().copy())
        td = step_mdp(td)
        if td["done"].any():
            td = env.reset(td)
    return np.array(rewards), np.array(original), calls


@pytest.mark.parametrize("batch", ["serial", "parallel"])
def test_transform_equals_the_gymnasium_wrapper_in_one_encoder_pass(noisy_model, batch):
    from rewarding_dino_gym.shaping.torchrl_transform import make_shaped_torchrl_env

    actions = np.random.default_rng(0).uniform(-1, 1, (2 * MAX + 2, 2, 2)).astype(np.float32)
    env = make_shaped_torchrl_env([fixed_start] * 2, noisy_model, PROMPT, batch=batch, base_reward="env")
    rewards, original, calls = run_torchrl(env, actions)
    env.close()
    assert calls == [1] * len(actions)  # both sub-envs' frames in one encoder pass per step
    for i in range(2):
        single = PBRSRewardWrapper(fixed_start(), noisy_model, prompt=PROMPT, base_reward="env")
        single.reset()
        for t in range(len(actions)):
            _, r, te, tr, info = single.step(actions[t, i])
            assert rewards[t, i] == pytest.approx(r, abs=1e-4), (t, i)  # across two episode ends
            assert original[t, i] == pytest.approx(info["original_env_rew"], abs=1e-6)
            if te or tr:
                single.reset()


def test_transform_refuses_an_unknown_base_reward(noisy_model):
    from rewarding_dino_gym.shaping.torchrl_transform import PBRSTransform

    with pytest.raises(ValueError, match="base_reward must be 'success' or 'env'"):
        PBRSTransform(noisy_model, PROMPT, base_reward="dense")
