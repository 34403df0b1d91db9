"""Every example script runs (tiny settings) and answers --help (the README snippets run in tests/test_docs.py)."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
import warnings
from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from rewarding_dino_gym import RenderSpec
from rewarding_dino_gym.model.encoders import EncoderSpec
from rewarding_dino_gym.model.reward_model import RewardModel, RewardModelConfig
from tests.conftest import TINY, tiny_config

ROOT = Path(__file__).resolve().parent.parent
EXAMPLES = sorted(p.stem for p in (ROOT / "examples").glob("*.py"))


def load_example(name: str) -> ModuleType:
    """An example by its file (examples/ is scripts a user copies, not a package)."""
    spec = importlib.util.spec_from_file_location(name, ROOT / "examples" / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


def save_tiny_model(path: Path, **config: object) -> Path:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the random-init encoder's surrogate warning
        model = RewardModel.from_config(RewardModelConfig(**config) if config else tiny_config())
    model.save_pretrained(path)
    return path


@pytest.fixture(scope="module")
def tiny_weights(tmp_path_factory):
    return save_tiny_model(tmp_path_factory.mktemp("w") / "model")


def test_the_examples_are_the_user_facing_ones():
    """Research scripts live in research/ (python -m research.NAME); examples/ holds what a user runs."""
    assert EXAMPLES == ["cleanrl_ppo", "own_env", "sb3_ppo", "score_video", "torchrl_ppo"]


@pytest.mark.parametrize("name", EXAMPLES)
def test_every_example_answers_help(name):
    env = {**os.environ, "MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}
    out = subprocess.run([sys.executable, f"examples/{name}.py", "--help"], cwd=ROOT, env=env, capture_output=True,
                         text=True, timeout=300)
    assert out.returncode == 0 and "usage:" in out.stdout, out.stderr[-2000:]


def test_sb3_ppo_trains_on_the_shaped_make_vec_env(tiny_weights, tmp_path):
    """SB3 PPO on gym.make_vec of the shaped id (SAME_STEP, SB3VecEnv): episodes of the shaped reward are logged
    with their success, and the saved policy loads."""
    from stable_baselines3 import PPO

    sb3 = load_example("sb3_ppo")
    args = sb3.parse(["--head", str(tiny_weights), "--num-envs", "2", "--steps", "64", "--n-steps", "16",
                      "--batch-size", "16", "--max-episode-steps", "10", "--out", str(tmp_path / "ppo.zip")])
    model = sb3.train(args)
    assert model.num_timesteps == 64 and model.n_envs == 2
    episodes = list(model.ep_info_buffer)
    assert len(episodes) >= 4 and all(e["l"] == 10 and np.isfinite(e["r"]) and "success" in e for e in episodes)
    assert len({round(e["r"], 6) for e in episodes}) > 1  # the learned potential's shaping varies by episode
    assert PPO.load(tmp_path / "ppo.zip", device="cpu").observation_space == model.observation_space
    with pytest.raises(SystemExit):
        sb3.parse(["--potential", "learned"])


@pytest.mark.parametrize("vectorization", ["sync", "async"])
def test_cleanrl_ppo_on_the_vector_wrapper(tiny_weights, vectorization):
    """CleanRL's wrapper stack over PBRSVectorWrapper: episodes finish, their statistics are of the shaped reward."""
    cleanrl = load_example("cleanrl_ppo")
    args = cleanrl.Args(task="window-close-v3", head=str(tiny_weights), num_envs=2, num_steps=16,
                        total_timesteps=64, num_minibatches=2, update_epochs=1, max_episode_steps=10,
                        vectorization=vectorization)
    result = cleanrl.train(args)
    assert result["steps"] == 64 and len(result["episodes"]) >= 4  # 2 envs x 32 steps, episodes of 10
    returns = [e["return"] for e in result["episodes"]]
    assert all(np.isfinite(returns)) and len(set(returns)) > 1


def test_own_env_registers_a_task_spec_and_makes_its_ids(tmp_path):
    """A user's MuJoCo env (Reacher) as a TaskSpec: register_task's ids are made with gym.make, the sparse one pays
    the spec's success test, the dense one the label; the shaped one runs with a head of the task's views."""
    own = load_example("own_env")
    spec = own.reacher_spec()
    head = save_tiny_model(tmp_path / "head", encoder=EncoderSpec(image_size=32, model_kwargs=dict(TINY)), num_views=2,
                           render=RenderSpec(width=32, height=32, **spec.render_overrides()))
    result = own.main(["--steps", "6", "--size", "32", "--head", str(head)])
    shaped, sparse, dense = result["ids"]
    assert (shaped, sparse, dense) == ("RewardingDINO/reacher-v0", "RewardingDINO/reacher-sparse-v0",
                                       "RewardingDINO/reacher-dense-v0")
    assert result[sparse]["reward"] == result[sparse]["success"]  # the sparse reward is the success test
    assert all(r < 0 for r in result[dense]["reward"])  # Reacher's own reward (minus the distance) as the label
    assert [v.shape for v in result["views"]] == [(32, 32, 3)] * 2 and result["views"][0].std() > 0
    potentials = result[shaped]["potential"]
    assert len(potentials) == 6 and all(np.isfinite(potentials)) and len(set(potentials)) > 1


def test_score_video_scores_a_recorded_episode_as_the_model_does(tiny_weights, tmp_path):
    """Offline scoring of recorded frames equals RewardModel.score on the same frames; CSV and curve written."""
    from PIL import Image

    score = load_example("score_video")
    out = tmp_path / "scores.csv"
    scores = score.main(["--model", str(tiny_weights), "--record", "window-close-v3", "--steps", "4",
                         "--out", str(out)])
    assert len(scores) == 5 and out.is_file() and out.with_suffix(".png").is_file()
    assert len(out.read_text().splitlines()) == 1 + 5
    model = RewardModel.from_pretrained(tiny_weights)
    views = [np.stack([np.asarray(Image.open(f)) for f in sorted((tmp_path / "frames" / cam).glob("*.png"))])
             for cam in model.config.render.cameras]
    np.testing.assert_allclose(scores, model.score(views, "close the window"), atol=1e-5)
    again = score.main(["--model", str(tiny_weights), "--views", *map(str, [tmp_path / "frames" / c for c in
                        model.config.render.cameras]), "--prompt", "close the window", "--out", str(out)])
    np.testing.assert_allclose(again, scores, atol=1e-6)  # the same frames as given views
    with pytest.raises(SystemExit):
        score.main(["--views", str(tmp_path)])  # no prompt for a user's own video


def test_torchrl_ppo_collects_shaped_batches_and_updates(tiny_weights):
    """PBRSTransform.from_env_fns + Collector + a tiny policy: batches of the shaped reward, the policy updated."""
    torchrl_ppo = load_example("torchrl_ppo")
    args = torchrl_ppo.parse(["--head", str(tiny_weights), "--num-envs", "2", "--max-episode-steps", "10",
                              "--frames-per-batch", "32", "--total-frames", "64", "--epochs", "1",
                              "--minibatch", "16", "--hidden", "16"])
    history = torchrl_ppo.train(args)
    assert [h["frames"] for h in history] == [32, 64]
    assert all(np.isfinite([h["shaped_reward"], h["env_reward"]]).all() and 0 <= h["success"] <= 1
               for h in history)
    assert all(h["shaped_reward"] != h["env_reward"] for h in history)  # shaped, not the env's own reward
