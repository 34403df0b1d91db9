"""rdino episode: one animation frame per state; the curves are pbrs' shaped reward of the head's phi, the same
rewards PBRSRewardWrapper pays on the same rollout; recorded views give rdino score's scores as phi."""

from __future__ import annotations

import csv

import imageio.v3 as iio
import numpy as np
import pytest

from rewarding_dino_gym.evaluation.episode_video import EpisodeConfig, animate_episode, make_policy, write_animation
from rewarding_dino_gym.evaluation.score import ScoreConfig, score_trajectory
from rewarding_dino_gym.shaping.pbrs import PBRSRewardWrapper, pbrs
from rewarding_dino_gym.tasks.catalogue import add_task
from rewarding_dino_gym.tasks.factory import expert_policy, make_task_env
from rewarding_dino_gym.tasks.spec import TaskSpec
from tests.evaluation.test_score import frames, write_folder
from tests.fake_envs import PointMassEnv
from tests.tasks.test_task_spec import POINT

PROMPT = "reach the green ball"


@pytest.fixture()
def point_task():
    spec = TaskSpec.from_dict(POINT)
    add_task(spec)  # the conftest's fixture forgets it after the test
    return spec.name


def counting_encoder(model):
    calls = []
    encode = model.encode_views
    model.encode_views = lambda views: calls.append(len(views[0])) or encode(views)
    return calls


def test_a_rollout_animates_every_state_over_the_wrappers_rewards(noisy_model, point_task, tmp_path):
    calls = counting_encoder(noisy_model)
    cfg = EpisodeConfig(task=point_task, out=tmp_path / "e.gif", seed=3, max_steps=9, batch_size=4)
    episode, figure = animate_episode(cfg, model=noisy_model, progress=False)
    assert len(episode.frames) == 10 and calls == [4, 4, 2]  # reset + 9 steps; one encoder pass per batch
    assert iio.imread(cfg.out, index=None).shape[0] == 10  # one animation frame per state
    reward, shaping, _ = pbrs(episode.phi[:-1], episode.phi[1:], episode.terminated, episode.base, cfg.gamma,
                              cfg.scale)
    np.testing.assert_array_equal(figure.lines["reward"].get_ydata(), reward)
    np.testing.assert_array_equal(figure.lines["phi"].get_ydata(), episode.phi)
    np.testing.assert_array_equal(figure.lines["env_reward"].get_ydata(), episode.env_reward)
    # the same rollout through the shaping wrapper, stepping and rendering one state at a time
    env = PBRSRewardWrapper(make_task_env(point_task, seed=3), noisy_model, prompt=PROMPT)
    obs, info = env.reset(seed=3)
    expert, paid, env_rewards = expert_policy(point_task), [], []
    for _ in range(9):
        obs, r, _, _, info = env.step(expert.get_action(obs))
        paid.append(r)
        env_rewards.append(info["original_env_rew"])
    env.close()
    np.testing.assert_allclose(figure.lines["reward"].get_ydata(), paid, atol=2e-4)
    np.testing.assert_allclose(episode.env_reward, env_rewards, atol=1e-12)
    rows = list(csv.DictReader(open(cfg.out.with_suffix(".csv"))))
    assert len(rows) == 10 and rows[0]["shaped_reward"] == ""
    np.testing.assert_allclose([float(r["shaped_reward"]) for r in rows[1:]], reward, atol=1e-5)


def test_recorded_views_give_the_scores_of_rdino_score(noisy_model, tmp_path):
    a, b = write_folder(tmp_path / "grip", frames(6)), write_folder(tmp_path / "corner", frames(6, seed=1))
    scores = score_trajectory(ScoreConfig(model=tmp_path, prompt="open the drawer", views=[a, b],
                                          out=tmp_path / "s.csv"), model=noisy_model)
    csv_scores = [float(r["score"]) for r in csv.DictReader(open(tmp_path / "s.csv"))]
    noisy_model.config.training.score_percentiles = [-0.5, 1.5]  # phi = (score + 0.5) / 2
    cfg = EpisodeConfig(views=[a, b], prompt="open the drawer", out=tmp_path / "r.gif", batch_size=4)
    episode, figure = animate_episode(cfg, model=noisy_model, progress=False)
    np.testing.assert_allclose(episode.phi, (np.array(csv_scores) + 0.5) / 2, atol=1e-5)
    np.testing.assert_allclose(csv_scores, scores, atol=1e-5)
    assert iio.imread(cfg.out, index=None).shape[0] == 6 and "env_reward" not in figure.lines
    np.testing.assert_allclose(figure.lines["reward"].get_ydata(),
                               cfg.scale * (cfg.gamma * episode.phi[1:] - episode.phi[:-1]), atol=1e-6)  # base 0


def test_policies_and_errors(tmp_path):
    from stable_baselines3 import PPO

    env = PointMassEnv(max_steps=10)
    obs, _ = env.reset(seed=0)
    zip_path = tmp_path / "ppo.zip"
    PPO("MlpPolicy", env, n_steps=32, batch_size=16, seed=0, device="cpu").save(zip_path)
    for ref in ("random", str(zip_path), "tests.fake_envs:PointMassExpert"):
        action = np.asarray(make_policy(ref, "point-reach", env, seed=0)(obs))
        assert action.shape == (2,) and env.action_space.contains(action.astype(np.float32))
    with pytest.raises(ValueError, match="--task"):
        animate_episode(EpisodeConfig(out=tmp_path / "x.gif"))
    with pytest.raises(ValueError, match="--prompt"):
        animate_episode(EpisodeConfig(views=[tmp_path], out=tmp_path / "x.gif"))
    with pytest.raises(ValueError, match=r"\.gif"):
        EpisodeConfig(task="drawer-open-v3", out=tmp_path / "x.avi")
    still = [np.full((8, 8, 3), 30 * k, np.uint8) for k in range(3)]
    try:
        write_animation(still, tmp_path / "x.mp4", fps=5)
    except ValueError as e:  # no ffmpeg plugin here: a clear message, no traceback of imageio's
        assert "imageio[ffmpeg]" in str(e)
    assert iio.imread(write_animation(still, tmp_path / "x.gif", fps=5), index=None).shape[0] == 3
