"""On-policy shaping diagnostics: the statistics are scipy's, and the SB3 callback logs and appends them."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import spearmanr

from rewarding_dino_gym.shaping.diagnostics import ShapingDiagnostics, read_diagnostics, rollout_statistics
from tests.fake_envs import PointMassEnv


def test_rollout_statistics_match_scipy_and_numpy():
    rng = np.random.default_rng(0)
    phi = rng.normal(size=200)
    analytic = phi + rng.normal(scale=0.5, size=200)
    shaping, success = rng.normal(size=200), rng.random(200) < 0.1
    s = rollout_statistics(phi, analytic, shaping, success.astype(float))
    assert s["phi_spearman"] == pytest.approx(spearmanr(phi, analytic).statistic)
    assert 0.6 < s["phi_spearman"] < 1.0
    assert (s["phi_mean"], s["phi_std"]) == pytest.approx((phi.mean(), phi.std()))
    assert s["success_rate"] == pytest.approx(success.mean()) and s["states"] == 200
    # no analytic reward (NaN) or a constant potential: no correlation, not a made-up number
    assert math.isnan(rollout_statistics(phi, np.full(200, np.nan), shaping, success)["phi_spearman"])
    assert math.isnan(rollout_statistics(np.ones(200), analytic, shaping, success)["phi_spearman"])
    with pytest.raises(ValueError, match="unequal length"):
        rollout_statistics(phi, analytic[:3], shaping, success)


def test_callback_logs_every_rollout_and_skips_terminal_states(tmp_path):
    """PPO on the point mass with phi = its dense reward of the state: phi and the env reward agree, Spearman 1."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.logger import configure
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper

    def make():
        return PBRSRewardWrapper(PointMassEnv(max_steps=20), lambda e, obs, info: e.unwrapped.dense_reward(),
                                 base_reward="env")

    venv = DummyVecEnv([make, make])
    model = PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu")
    model.set_logger(configure(str(tmp_path / "log"), ["csv"]))
    diag = ShapingDiagnostics(tmp_path / "diag.csv")
    model.learn(3 * 64, callback=diag)
    cols = read_diagnostics(tmp_path / "diag.csv")
    assert list(cols["steps"]) == [64, 128, 192] and list(cols["states"]) == [64, 64, 64]
    np.testing.assert_allclose(cols["phi_spearman"], 1.0)
    assert (cols["phi_std"] > 0).all()
    logged = (tmp_path / "log" / "progress.csv").read_text().splitlines()[0]
    assert "rdino/phi_spearman" in logged and "rdino/phi_mean" in logged
    # a resumed run appends to the same file
    diag2 = ShapingDiagnostics(tmp_path / "diag.csv")
    model.learn(64, callback=diag2, reset_num_timesteps=False)
    assert list(read_diagnostics(tmp_path / "diag.csv")["steps"]) == [64, 128, 192, 256]


def test_spearman_is_per_episode_not_pooled_over_sub_envs_goals(tmp_path):
    """Sub-env 1's potential is offset by +5 (another goal, another level): each episode is ranked perfectly
    (per-episode Spearman 1), while pooled over both sub-envs the offset hides it."""
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper

    def make(offset):
        return lambda: PBRSRewardWrapper(PointMassEnv(max_steps=20),
                                         lambda e, obs, info: e.unwrapped.dense_reward() + offset, base_reward="env")

    venv = DummyVecEnv([make(0.0), make(5.0)])
    diag = ShapingDiagnostics(tmp_path / "diag.csv")
    PPO("MlpPolicy", venv, n_steps=32, batch_size=32, n_epochs=1, seed=0, device="cpu").learn(2 * 64, callback=diag)
    cols = read_diagnostics(tmp_path / "diag.csv")
    assert (cols["episodes"] >= 2).all()  # 2 envs x 32 steps, episodes of 20
    np.testing.assert_allclose(cols["phi_spearman"], 1.0)
    assert (cols["phi_spearman_pooled"] < 0.95).all()


def test_callback_on_the_drop_in_path_sees_each_episode_as_the_vector_env_does(noisy_model):
    """SB3VecEnv over a SAME_STEP PBRSVectorWrapper (the RL grid's path): episodes straddle rollouts and end by
    autoreset inside a step, yet each rollout's per-episode Spearman is exactly the one computed from the vector
    env's own info (the reached state's phi and reward, from ``final_info`` where a sub-env ended)."""
    from gymnasium.vector import AutoresetMode, VectorWrapper
    from stable_baselines3 import PPO

    from rewarding_dino_gym.shaping.diagnostics import spearman
    from rewarding_dino_gym.shaping.gym_vector import PBRSVectorWrapper
    from rewarding_dino_gym.shaping.sb3 import SB3VecEnv

    class Record(VectorWrapper):
        def __init__(self, env):
            super().__init__(env)
            self.steps: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []

        def step(self, actions):
            obs, rewards, term, trunc, info = self.env.step(actions)
            self.steps.append((info["rdino/potential"].copy(), info["original_env_rew"].copy(), term | trunc))
            return obs, rewards, term, trunc, info

    n, n_steps = 2, 8  # episodes of 5 steps: they end mid-rollout and run on into the next one
    envs = Record(PBRSVectorWrapper.from_env_fns([lambda: PointMassEnv(max_steps=5)] * n, noisy_model, "reach the ball",
                                         base_reward="env", autoreset_mode=AutoresetMode.SAME_STEP))
    diag = ShapingDiagnostics(None)
    PPO("MlpPolicy", SB3VecEnv(envs), n_steps=n_steps, batch_size=16, n_epochs=1, seed=0,
        device="cpu").learn(3 * n * n_steps, callback=diag)
    running: list[list[tuple[float, float]]] = [[] for _ in range(n)]
    expected: list[list[float]] = []
    for t, (phi, reward, done) in enumerate(envs.steps):
        if t % n_steps == 0:
            expected.append([])
        for i in range(n):
            running[i].append((phi[i], reward[i]))
            if done[i]:
                states = np.asarray(running[i])
                expected[-1].append(spearman(states[:, 0], states[:, 1]))
                running[i] = []
    assert len(diag.history) == 3 and all(len(e) >= n for e in expected)
    for row, rhos in zip(diag.history, expected):
        assert row["episodes"] == len(rhos)
        assert row["phi_spearman"] == pytest.approx(np.nanmean(rhos), abs=1e-12)
    assert np.ptp([r["phi_spearman"] for r in diag.history]) > 0  # real, differing correlations
    envs.close()
