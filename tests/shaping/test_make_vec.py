"""``gym.make_vec`` of the registered ids: batched (one encoder pass), seeded apart as gymnasium's vector envs are,
reproducible, equal to single wrappers; Meta-World's layout follows ``reset(seed=)``; one set of shaping defaults;
SB3 trains on it through ``SB3VecEnv``."""

from __future__ import annotations

import inspect
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import rewarding_dino_gym  # noqa: F401
from rewarding_dino_gym.common import defaults
from rewarding_dino_gym.hub.load import load_head
from rewarding_dino_gym.shaping.gym_vector import PBRSVectorWrapper
from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper
from tests.conftest import tiny_config
from tests.tolerances import assert_float32_close

TASK, ID, N = "window-close-v3", "RewardingDINO/window-close-v3", 3


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """A tiny head with perturbed weights (so potentials differ between states), saved as a model directory."""
    import torch

    from rewarding_dino_gym.model.reward_model import RewardModel

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        model = RewardModel.from_config(tiny_config())
    g = torch.Generator().manual_seed(0)
    with torch.no_grad():
        for p in model.head.parameters():
            p.add_(torch.randn(p.shape, generator=g, dtype=p.dtype) * 0.05)
    path = tmp_path_factory.mktemp("w") / "model"
    model.save_pretrained(path)
    return str(path)


def goals(obs: np.ndarray) -> list[tuple[float, ...]]:
    return [tuple(np.round(o[36:39], 6)) for o in obs]  # Meta-World's goal position, obs dims 36:39


def test_metaworld_layout_follows_reset_seed():
    env = gym.make("RewardingDINO/window-close-sparse-v3")
    a, b, a2 = (goals(env.reset(seed=s)[0][None])[0] for s in (0, 1, 0))
    assert a == a2 and a != b
    other = gym.make("RewardingDINO/window-close-sparse-v3")  # a fresh env, another process's view
    assert goals(other.reset(seed=1)[0][None])[0] == b
    env.close(), other.close()


@pytest.mark.filterwarnings("ignore::UserWarning")
def test_make_vec_batches_seeds_apart_and_repeats(weights):
    envs = gym.make_vec(ID, num_envs=N, head=weights)
    assert isinstance(envs, PBRSVectorWrapper) and envs.num_envs == N
    assert envs.scale == defaults.DEFAULT_SCALE and envs.gamma == defaults.DEFAULT_GAMMA
    model = envs.potential.model
    assert model is load_head(weights) is load_head(weights, device="cpu")  # the process's one copy of the head
    calls = model.image_encoder.calls
    obs, _ = envs.reset(seed=0)
    assert model.image_encoder.calls == calls + 1  # every sub-env's first frame in one pass
    assert len(set(goals(obs))) == N  # N distinct layouts
    for _ in range(3):
        before = model.image_encoder.calls
        envs.step(envs.action_space.sample())
        assert model.image_encoder.calls == before + 1  # one encoder pass per vector step
    again = gym.make_vec(ID, num_envs=N, head=weights)
    assert goals(again.reset(seed=0)[0]) == goals(obs)  # a fresh make_vec with the same seed repeats them
    assert goals(again.reset(seed=1)[0])[:-1] == goals(obs)[1:]  # sub-env i of seed s follows seed s + i
    envs.close(), again.close()


@pytest.mark.filterwarnings("ignore::UserWarning")
@pytest.mark.parametrize("strategy", ["sync", "async"])
def test_make_vec_rewards_equal_single_wrappers(weights, strategy):
    envs = gym.make_vec(ID, num_envs=2, head=weights, vector_strategy=strategy, max_episode_steps=6,
                        autoreset_mode=AutoresetMode.SAME_STEP)
    singles = [gym.make(ID, head=weights, max_episode_steps=6) for _ in range(2)]
    obs, info = envs.reset(seed=7)
    for i, env in enumerate(singles):
        o, single_info = env.reset(seed=7 + i)
        np.testing.assert_allclose(obs[i], o)
        assert_float32_close(envs._phi[i], single_info["rdino/potential"])  # batch 2 vs 1: tests/tolerances.py
    actions = np.random.default_rng(0).uniform(-1, 1, (8, 2, 4)).astype(np.float32)
    for t in range(len(actions)):  # across one auto-reset at step 6
        _, rewards, term, trunc, _ = envs.step(actions[t])
        for i, env in enumerate(singles):
            _, r, te, tr, _ = env.step(actions[t, i])
            # a batch of 2 vs 1 in the encoder differs by ~1e-6 in phi; the default scale 10 multiplies it
            assert rewards[i] == pytest.approx(r, abs=1e-4), (t, i)
            assert (bool(term[i]), bool(trunc[i])) == (te, tr)
            if te or tr:
                env.reset()
    envs.close()
    for env in singles:
        env.close()


def test_gymnasiums_own_sync_and_async_modes_are_seeded_apart():
    """vectorization_mode="sync"/"async" vectorise single shaped envs (gymnasium's path): seeded apart as well."""
    for mode in ("sync", "async"):
        envs = gym.make_vec(ID, num_envs=N, vectorization_mode=mode, potential="analytic")
        first = goals(envs.reset(seed=0)[0])
        assert len(set(first)) == N
        unseeded = goals(envs.reset()[0])
        assert len(set(unseeded)) == N  # the streams continue apart
        envs.close()
    batched = gym.make_vec(ID, num_envs=N, potential="analytic")
    assert goals(batched.reset(seed=0)[0]) == first
    batched.close()


def test_make_vec_kwargs_are_honoured_or_refused_clearly():
    seen = []

    def tag(env):
        seen.append(type(env).__name__)
        return env

    envs = gym.make_vec(ID, num_envs=2, potential="analytic", env_wrappers=[tag])
    assert len(seen) == 2
    envs.close()
    envs = gym.make_vec(ID, num_envs=2, vectorization_mode="sync", wrappers=[tag], potential="analytic",
                        vector_kwargs={"autoreset_mode": AutoresetMode.SAME_STEP})
    assert len(seen) == 4 and envs.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    envs.close()
    with pytest.raises(gym.error.Error, match="wrappers"):
        gym.make_vec(ID, num_envs=2, wrappers=[tag], potential="analytic")
    with pytest.raises(ValueError, match="vector_strategy must be 'sync' or 'async'"):
        gym.make_vec(ID, num_envs=2, vector_strategy="threads", potential="analytic")
    with pytest.raises(ValueError, match="num_envs must be >= 1"):
        gym.make_vec(ID, num_envs=0, potential="analytic")


def test_one_set_of_shaping_defaults():
    from rewarding_dino_gym import registration
    from rewarding_dino_gym.shaping import sb3
    from rewarding_dino_gym.shaping.torchrl_transform import PBRSTransform

    def default(fn, name):
        return inspect.signature(fn).parameters[name].default

    owners = [PBRSRewardWrapper.__init__, PBRSVectorWrapper.__init__, PBRSVectorWrapper.from_env_fns,
              sb3.PBRSVecEnvWrapper.__init__, sb3.PBRSVecEnvWrapper.from_env_fns, PBRSTransform.__init__,
              PBRSTransform.from_env_fns, registration.make_shaped, registration.make_shaped_vec]
    for fn in owners:
        assert default(fn, "gamma") == defaults.DEFAULT_GAMMA, fn
        assert default(fn, "scale") == defaults.DEFAULT_SCALE == 10.0, fn
        assert default(fn, "base_reward") == defaults.DEFAULT_BASE_REWARD, fn
    from research import ppo
    from tests.test_examples import load_example

    assert ppo.Args().scale == defaults.DEFAULT_SCALE
    cleanrl = load_example("cleanrl_ppo").Args()
    assert (cleanrl.scale, cleanrl.gamma) == (defaults.DEFAULT_SCALE, defaults.DEFAULT_GAMMA)


def test_sb3_trains_on_make_vec_and_logs_the_shaped_return():
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor

    from rewarding_dino_gym.shaping.sb3 import SB3VecEnv

    with pytest.raises(ValueError, match="SAME_STEP"):
        SB3VecEnv(gym.make_vec(ID, num_envs=2, potential="analytic"))
    envs = gym.make_vec(ID, num_envs=2, potential="analytic", max_episode_steps=10,
                        autoreset_mode=AutoresetMode.SAME_STEP)
    venv = VecMonitor(SB3VecEnv(envs))
    shaped = np.zeros(2)
    returns = []
    venv.seed(3)
    venv.reset()
    for _ in range(12):
        venv.step_async(np.stack([venv.action_space.sample() for _ in range(2)]))
        _, r, dones, infos = venv.step_wait()
        shaped += r
        for i in np.flatnonzero(dones):
            assert "terminal_observation" in infos[i] and infos[i]["TimeLimit.truncated"]
            assert "rdino/shaping" in infos[i] and "success" in infos[i]
            returns.append((infos[i]["episode"]["r"], shaped[i]))
            shaped[i] = 0.0
    assert len(returns) == 2
    for logged, summed in returns:  # VecMonitor's return is the shaped one, not Meta-World's dense one
        assert logged == pytest.approx(summed, abs=1e-4)
    model = PPO("MlpPolicy", venv, n_steps=16, batch_size=16, n_epochs=1, seed=0, device="cpu").learn(32)
    assert model.num_timesteps == 32
    venv.close()
