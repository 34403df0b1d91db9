"""PBRSRewardWrapper: closed-form telescoping, terminal/truncation, one encoder pass per step, env checkers."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

from rewarding_dino_gym.model.reward_model import RewardModel
from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper
from tests.conftest import tiny_config
from tests.fake_envs import PointMassEnv


def phi(env, obs, info):
    return env.unwrapped.dense_reward()


class TerminateAt(gym.Wrapper):
    def __init__(self, env, k):
        super().__init__(env)
        self.k, self.t = k, 0

    def reset(self, **kw):
        self.t = 0
        return self.env.reset(**kw)

    def step(self, a):
        obs, r, term, trunc, info = self.env.step(a)
        self.t += 1
        return obs, r, term or self.t >= self.k, trunc, info


def rollout(env, steps, seed=0):
    obs, info = env.reset(seed=seed)
    phis, shaping, rewards = [info["rdino/potential"]], [], []
    for _ in range(steps):
        obs, r, term, trunc, info = env.step(np.array([0.7, 0.4]))
        phis.append(info["rdino/potential"])
        shaping.append(info["rdino/shaping"])
        rewards.append(r)
        if term or trunc:
            return phis, shaping, rewards, term, trunc, info
    raise AssertionError("episode did not end")


@pytest.mark.parametrize("gamma", [1.0, 0.9])
def test_truncated_episode_telescopes_to_closed_form(gamma):
    env = PBRSRewardWrapper(PointMassEnv(max_steps=12), phi, gamma=gamma, scale=2.0)
    phis, shaping, rewards, term, trunc, info = rollout(env, 50)
    assert trunc and not term and len(shaping) == 12
    for t, f in enumerate(shaping):  # per step: scale * (gamma phi(s') - phi(s))
        assert f == pytest.approx(2.0 * (gamma * phis[t + 1] - phis[t]))
    discounted = sum(gamma**t * f for t, f in enumerate(shaping))
    assert discounted == pytest.approx(2.0 * (gamma**12 * phis[-1] - phis[0]))
    assert phis[-1] != 0.0  # truncation keeps the real potential (the learner bootstraps from it)
    assert info["original_env_rew"] == pytest.approx(env.unwrapped.dense_reward())
    assert rewards[-1] == pytest.approx(info["rdino/base_reward"] + shaping[-1])


def test_terminal_state_has_zero_potential():
    env = PBRSRewardWrapper(TerminateAt(PointMassEnv(max_steps=50), 7), phi, gamma=0.95)
    phis, shaping, _, term, _, _ = rollout(env, 50)
    assert term and phis[-1] == 0.0
    assert sum(0.95**t * f for t, f in enumerate(shaping)) == pytest.approx(-env.scale * phis[0])


def test_base_reward_modes():
    env = PBRSRewardWrapper(PointMassEnv(), phi, base_reward="env")
    env.reset(seed=0)
    _, r, *_, info = env.step(np.zeros(2))
    assert info["rdino/base_reward"] == pytest.approx(info["original_env_rew"])
    env = PBRSRewardWrapper(PointMassEnv(), phi, base_reward=lambda obs, r, info: 5.0)
    env.reset(seed=0)
    assert env.step(np.zeros(2))[4]["rdino/base_reward"] == 5.0


@pytest.fixture()
def model_env(tiny_encoder, text_encoder):
    model = RewardModel.from_config(tiny_config(cameras=("gripperPOV", "corner")), image_encoder=tiny_encoder,
                                    text_encoder=text_encoder)
    return PBRSRewardWrapper(PointMassEnv(max_steps=6), model, prompt="reach the green ball"), model


def test_encoder_runs_once_per_step(model_env):
    env, model = model_env
    calls = model.image_encoder.calls
    env.reset(seed=0)
    assert model.image_encoder.calls == calls + 1
    for k in range(6):
        env.step(env.action_space.sample())
        assert model.image_encoder.calls == calls + 2 + k


def test_prompt_change_rescores_cached_frame_without_encoder(model_env):
    import torch

    env, model = model_env
    with torch.no_grad():  # FiLM off its identity init, so prompts give different scores
        for p in model.head.film.parameters():
            p.add_(torch.randn_like(p) * 0.2)
    _, info = env.reset(seed=0)
    calls, before = model.image_encoder.calls, env._phi
    env.set_prompt("push the box to the left")
    assert model.image_encoder.calls == calls and env._phi != before
    views = [f[None] for f in env.potential.frames(env)]
    assert env._phi == pytest.approx(env.potential.from_frames([[v[0] for v in views]])[0], abs=1e-5)
    sched = PBRSRewardWrapper(PointMassEnv(max_steps=6), model, prompt="reach the green ball",
                              prompt_schedule=lambda t, info: "reach the green ball" if t < 3 else "go home")
    sched.reset(seed=0)
    prompts = [sched.step(np.zeros(2))[4]["rdino/prompt"] for _ in range(5)]
    assert prompts == ["reach the green ball"] * 3 + ["go home"] * 2


def test_env_checkers_pass_over_wrapped_mujoco_env(model_env):
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    env, _ = model_env
    check_env(env, skip_render_check=True)
    sb3_check_env(env, warn=False)
    check_env(PBRSRewardWrapper(PointMassEnv(), phi), skip_render_check=True)


def test_bad_inputs(tiny_encoder, text_encoder):
    model = RewardModel.from_config(tiny_config(cameras=("gripperPOV", "behindGripper")),
                                    image_encoder=tiny_encoder, text_encoder=text_encoder)
    with pytest.raises(ValueError, match=r"unknown camera.*behindGripper"):
        PBRSRewardWrapper(PointMassEnv(), model, prompt="reach")
    with pytest.raises(TypeError, match="not a MuJoCo env"):
        PBRSRewardWrapper(gym.make("CartPole-v1"), model, prompt="balance")
    with pytest.raises(ValueError, match="non-empty"):
        PBRSRewardWrapper(PointMassEnv(), model, prompt="")
    with pytest.raises(ValueError, match="needs prompt"):
        PBRSRewardWrapper(PointMassEnv(), model)
    with pytest.raises(ValueError, match="potential is required"):
        PBRSRewardWrapper(PointMassEnv())
    with pytest.raises(ValueError, match="gamma"):
        PBRSRewardWrapper(PointMassEnv(), phi, gamma=1.5)
    with pytest.raises(TypeError, match="evaluate_state"):
        PBRSRewardWrapper(PointMassEnv(), "analytic").reset(seed=0)


def test_over_metaworld_gymnasiums_checker_passes_and_sb3s_fails_only_as_metaworld_does():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    from rewarding_dino_gym.tasks.factory import make_metaworld_env

    messages = []
    for wrap in (False, True):
        env = make_metaworld_env("drawer-open-v3", seed=0)
        env = PBRSRewardWrapper(env, "analytic") if wrap else env
        check_env(env, skip_render_check=True)  # its declared goal bounds hold (tasks.factory.MetaWorldGoalBounds)
        with pytest.raises((AssertionError, ValueError)) as err:  # compute_reward: SB3 takes it for a GoalEnv
            sb3_check_env(env, warn=False)
        messages.append(str(err.value).split("\n")[0])
        env.close()
    assert messages[0] == messages[1]


def test_non_finite_potential_is_a_clear_error():
    env = PBRSRewardWrapper(PointMassEnv(max_steps=5), lambda e, o, i: float("nan"), base_reward="env")
    with pytest.raises(ValueError, match=r"potential is not finite \(\[nan\]\) at reset.*callable"):
        env.reset(seed=0)
    calls = iter([0.5, float("inf")])
    env = PBRSRewardWrapper(PointMassEnv(max_steps=5), lambda e, o, i: next(calls), base_reward="env")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"not finite \(\[inf\]\) at s'"):
        env.step(np.zeros(2, np.float32))


def test_shaping_rule_is_one_pure_function():
    from rewarding_dino_gym.shaping.pbrs import check_gamma, pbrs

    r, f, nxt = pbrs(np.array([0.2, 0.2]), np.array([0.5, 0.5]), np.array([False, True]), np.array([1.0, 0.0]),
                     0.9, 10.0)
    np.testing.assert_allclose(nxt, [0.5, 0.0])  # a true terminal state has phi = 0
    np.testing.assert_allclose(f, [10 * (0.9 * 0.5 - 0.2), 10 * (0.0 - 0.2)])
    np.testing.assert_allclose(r, [1.0 + f[0], f[1]])
    with pytest.raises(ValueError, match=r"gamma must be in \(0, 1\]"):
        check_gamma(0.0)


def test_wrapper_records_constructor_args_and_types():
    env = PBRSRewardWrapper(PointMassEnv(), phi, gamma=0.95, scale=3.0)
    assert isinstance(env, gym.utils.RecordConstructorArgs)
    assert env._saved_kwargs["gamma"] == 0.95 and env._saved_kwargs["scale"] == 3.0


def test_warns_once_outside_the_models_training_tasks_and_prompts(tiny_encoder, text_encoder):
    import warnings

    from rewarding_dino_gym.shaping.pbrs import OutsideTrainingWarning, warn_outside_training

    m = RewardModel.from_config(tiny_config(), image_encoder=tiny_encoder, text_encoder=text_encoder)
    m.config.training.tasks = ["drawer-open-v3"]
    m.config.training.prompts = {"drawer-open-v3": ["open the drawer"]}
    m.config.training.held_out_prompts = {"drawer-open-v3": ["get the drawer open"]}
    with pytest.warns(OutsideTrainingWarning, match=r"trained on tasks \['drawer-open-v3'\], not on task 'door-open"):
        assert warn_outside_training(m, task="door-open-v3")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not warn_outside_training(m, task="door-open-v3")  # once
        assert not warn_outside_training(m, task="drawer-open-v3")
        assert not warn_outside_training(m, prompt="get the drawer open")
    with pytest.warns(OutsideTrainingWarning, match="prompt 'fly to the moon'"):
        PBRSRewardWrapper(PointMassEnv(), m, prompt="fly to the moon")


def _render_views_steps(layout: str | None) -> tuple[list[dict], dict]:
    """The infos of a reset (a copy, as it was returned) and two steps of a RenderViews point mass, and the reset's
    own info dict after the steps (``layout`` None: the default layout)."""
    from rewarding_dino_gym.rendering.spec import RenderSpec
    from rewarding_dino_gym.shaping.pbrs import RenderViews

    spec = RenderSpec(cameras=("corner", "topview"), width=16, height=16)
    kw = {} if layout is None else {"info_layout": layout}
    env = RenderViews(PointMassEnv(max_steps=5), spec, **kw)
    reset_info = env.reset(seed=0)[1]
    infos = [dict(reset_info)]
    infos += [env.step(np.array([0.7, 0.4], np.float32))[4] for _ in range(2)]
    env.close()
    return infos, reset_info


def test_render_views_default_layout_is_a_list_and_torchrl_layout_stacks_the_same_views():
    from rewarding_dino_gym.shaping.pbrs import FRAMES_KEY, RenderViews

    (plain, plain_reset), (torchrl, torchrl_reset) = _render_views_steps(None), _render_views_steps("torchrl")
    for t, (g, r) in enumerate(zip(plain, torchrl, strict=True)):
        assert isinstance(g[FRAMES_KEY], list) and [f.shape for f in g[FRAMES_KEY]] == [(16, 16, 3)] * 2
        stacked = r[RenderViews.TORCHRL_FRAMES_KEY]  # one uint8 array: TorchRL's info reader takes no lists
        assert isinstance(stacked, np.ndarray) and stacked.dtype == np.uint8 and stacked.shape == (2, 16, 16, 3)
        np.testing.assert_array_equal(stacked, np.stack(g[FRAMES_KEY]))  # the same views, whichever layout
        assert stacked.any(), t  # rendered, not blank
        success = r[RenderViews.TORCHRL_SUCCESS_KEY]
        assert success.dtype == np.float32 and success == float(g["success"])
        assert RenderViews.TORCHRL_FRAMES_KEY not in g and FRAMES_KEY not in r
    # a reset's frames leave its info at the first step (SB3's worker re-sends that dict with every step)
    assert FRAMES_KEY not in plain_reset and RenderViews.TORCHRL_FRAMES_KEY not in torchrl_reset


def test_render_views_refuses_an_unknown_info_layout():
    from rewarding_dino_gym.rendering.spec import RenderSpec
    from rewarding_dino_gym.shaping.pbrs import RenderViews

    with pytest.raises(ValueError, match=r"info_layout must be one of \('gymnasium', 'torchrl'\), got 'tensordict'"):
        RenderViews(PointMassEnv(), RenderSpec(cameras=("corner",), width=16, height=16), info_layout="tensordict")
