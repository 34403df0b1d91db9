"""TorchRL: the shaping Transform equals the gymnasium wrapper on the same episodes and scores a batched env in
one encoder pass per step (SerialEnv and ParallelEnv); its env passes TorchRL's own spec check (over a fake env and
over real Meta-World envs) and fills a ``Collector``'s batches with the shaped reward; ``ViewsInInfo`` is a
deprecated ``RenderViews``."""

from __future__ import annotations

from functools import partial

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
    from rewarding_dino_gym.shaping.torchrl_transform import PBRSTransform

    actions = np.random.default_rng(0).uniform(-1, 1, (2 * MAX + 2, 2, 2)).astype(np.float32)
    env = PBRSTransform.from_env_fns([fixed_start] * 2, noisy_model, PROMPT, batch=batch, base_reward="env")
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


@pytest.mark.parametrize("batch", ["serial", "parallel"])
def test_shaped_env_passes_torchrl_check_env_specs(noisy_model, batch):
    from torchrl.envs.utils import check_env_specs

    from rewarding_dino_gym.shaping.torchrl_transform import PBRSTransform

    n = 2 if batch == "serial" else 1  # one worker keeps the parallel case's start-up short; its specs are the same
    env = PBRSTransform.from_env_fns([fixed_start] * n, noisy_model, PROMPT, batch=batch, base_reward="env")
    try:
        # per-step rewards only under "next" (reward spec); phi(s) an observation, set by reset and by each step
        assert {"original_reward", "rdino_shaping"} <= set(env.full_reward_spec.keys())
        assert "rdino_potential" in env.full_observation_spec.keys()
        check_env_specs(env)  # a rollout across an episode end, stacked and compared with the specs
    finally:
        env.close(raise_if_closed=False)


# torchrl.collectors' own import warns about its deprecated weight updaters: not this package's concern
@pytest.mark.filterwarnings("ignore:Creating .*WeightUpdater:DeprecationWarning")
def test_collector_batches_carry_the_shaped_reward_and_carried_potentials(noisy_model):
    from torchrl.collectors import Collector

    from rewarding_dino_gym.shaping.torchrl_transform import PBRSTransform

    # episodes of 3 and 4 steps: over 8 steps the sub-envs reset apart from each other (partial resets)
    fns = [partial(FixedStart, max_steps=3), partial(FixedStart, max_steps=4)]
    env = PBRSTransform.from_env_fns(fns, noisy_model, PROMPT, batch="serial", base_reward="env")
    transform = env.transform
    collector = Collector(env, None, frames_per_batch=8, total_frames=16)  # no policy: random actions
    try:
        batches = [b.clone() for b in collector]
    finally:
        collector.shutdown()
    assert len(batches) == 2 and all(b.shape == (2, 4) for b in batches)
    data = torch.cat(batches, dim=1)
    assert data["next", "done"].sum() >= 3  # both episode lengths ended at least once
    nxt = data["next"]
    phi, phi_next = data["rdino_potential"], nxt["rdino_potential"]
    # phi of the batch's states, scored again here: the reset's phi too, and 0 after a true terminal state
    assert torch.allclose(phi, transform._phi(data["rdino_frames"]), atol=1e-5)
    scored_next = transform._phi(nxt["rdino_frames"])
    assert torch.allclose(phi_next, torch.where(nxt["terminated"], 0.0, scored_next), atol=1e-5)
    shaping = transform.scale * (transform.gamma * phi_next - phi)
    assert torch.allclose(nxt["rdino_shaping"], shaping, atol=1e-5)
    assert torch.allclose(nxt["reward"], nxt["original_reward"] + shaping, atol=1e-5)
    assert not torch.equal(nxt["reward"], nxt["original_reward"])
    done = nxt["done"][:, :-1]  # phi(s') is the next step's phi(s) unless the sub-env was reset in between
    assert torch.equal(phi[:, 1:][~done], phi_next[:, :-1][~done])


def drawer_env():
    """A real Meta-World env, episodes of 2 steps so that the spec check's 3-step rollouts cross an episode end."""
    from rewarding_dino_gym.tasks.factory import make_task_env

    return make_task_env("drawer-open-v3", seed=None, max_episode_steps=2)


def test_bare_metaworld_env_passes_torchrl_check_env_specs():
    from torchrl.envs import GymWrapper
    from torchrl.envs.utils import check_env_specs

    env = GymWrapper(drawer_env())
    try:
        goal = env.observation_spec["observation"].space
        assert bool((goal.low[36:39] < goal.high[36:39]).all())  # Meta-World's own 0..0 failed the check
        check_env_specs(env, break_when_any_done="both")
    finally:
        env.close(raise_if_closed=False)


@pytest.mark.parametrize("base_reward", ["success", "env"])
def test_shaped_metaworld_envs_pass_torchrl_check_env_specs(tiny_model, base_reward):
    from torchrl.envs.utils import check_env_specs

    from rewarding_dino_gym.shaping.torchrl_transform import PBRSTransform

    env = PBRSTransform.from_env_fns([drawer_env] * 2, tiny_model, "open the drawer", base_reward=base_reward)
    try:
        check_env_specs(env, break_when_any_done="both")  # rollouts stopped at and run across episode ends
        frames = env.reset()["rdino_frames"]
        assert frames.shape == (2, 2, 32, 32, 3) and frames.dtype == torch.uint8 and bool(frames.any())
    finally:
        env.close(raise_if_closed=False)


def test_torchrl_envs_render_through_render_views_and_views_in_info_is_deprecated():
    from rewarding_dino_gym.rendering.spec import RenderSpec
    from rewarding_dino_gym.shaping.pbrs import RenderViews
    from rewarding_dino_gym.shaping.torchrl_transform import ViewsInInfo, make_torchrl_env

    spec = RenderSpec(cameras=("corner", "topview"), width=16, height=16)
    env = make_torchrl_env(fixed_start, spec)
    assert type(env._env) is RenderViews and env._env.info_layout == "torchrl"  # the one wrapper, not the alias
    env.close()
    with pytest.warns(DeprecationWarning, match=r"ViewsInInfo is deprecated .*RenderViews\(env, spec, "
                                                r"info_layout=\"torchrl\"\)"):
        old = ViewsInInfo(fixed_start(), spec)
    _, info = old.reset()
    assert isinstance(old, RenderViews) and info["rdino_frames"].shape == (2, 16, 16, 3)
    assert info["rdino_success"].dtype == np.float32
    old.close()
