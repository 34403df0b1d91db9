"""Registered ids: shaped and sparse variants for every Meta-World v3 task, the module: prefix, errors."""

from __future__ import annotations

import subprocess
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import rewarding_dino_gym  # noqa: F401


def test_every_v3_task_has_both_variants():
    from rewarding_dino_gym.tasks.catalogue import metaworld_v3_tasks

    tasks = metaworld_v3_tasks()
    assert len(tasks) == 50
    for t in tasks:
        name = t.removesuffix("-v3")
        assert f"RewardingDINO/{name}-v3" in gym.registry and f"RewardingDINO/{name}-sparse-v3" in gym.registry


def test_sparse_and_analytic_variants_step():
    env = gym.make("RewardingDINO/drawer-open-sparse-v3", seed=0)
    env.reset()
    _, r, *_, info = env.step(env.action_space.sample())
    assert r in (0.0, 1.0) and "original_env_rew" in info
    env.close()
    env = gym.make("RewardingDINO/drawer-open-v3", potential="analytic", seed=0)
    _, info = env.reset()
    assert 0.0 <= info["rdino/potential"] <= 1.0
    _, r, *_, info = env.step(np.zeros(4, np.float32))
    assert r == pytest.approx(info["rdino/base_reward"] + info["rdino/shaping"])
    env.close()


def test_module_prefix_registers_without_import():
    code = ("import gymnasium as gym; env = gym.make('rewarding_dino_gym:RewardingDINO/window-close-sparse-v3'); "
            "env.reset(); print('OK', type(env.unwrapped).__name__)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-1500:]
    assert "OK" in out.stdout


def test_missing_weights_is_a_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="not a model directory"):
        gym.make("RewardingDINO/drawer-open-v3", head=str(tmp_path / "nope"))


def _cleanrl_env(env_id, gamma=0.99, **kw):
    """CleanRL's ppo_continuous_action.py wrapper stack (gymnasium 1.x), over a registered id."""

    def thunk():
        env = gym.make(env_id, **kw)
        env = gym.wrappers.FlattenObservation(env)
        env = gym.wrappers.RecordEpisodeStatistics(env)
        env = gym.wrappers.ClipAction(env)
        env = gym.wrappers.NormalizeObservation(env)
        env = gym.wrappers.TransformObservation(env, lambda obs: np.clip(obs, -10, 10), env.observation_space)
        env = gym.wrappers.NormalizeReward(env, gamma=gamma)
        env = gym.wrappers.TransformReward(env, lambda reward: np.clip(reward, -10, 10))
        return env

    return thunk


@pytest.mark.parametrize("mode", ["next_step", "same_step"])
def test_registered_ids_work_under_cleanrls_stack_and_record_the_shaped_return(mode):
    autoreset = {"next_step": gym.vector.AutoresetMode.NEXT_STEP, "same_step": gym.vector.AutoresetMode.SAME_STEP}
    envs = gym.vector.SyncVectorEnv(
        [_cleanrl_env("RewardingDINO/drawer-open-v3", potential="analytic", scale=10.0, seed=s) for s in range(2)],
        autoreset_mode=autoreset[mode])
    envs.reset(seed=0)
    shaped = np.zeros(2)
    episodes = []
    for _ in range(502):  # Meta-World's own 500-step limit ends the episodes, as in a real run
        _, _, term, trunc, infos = envs.step(envs.action_space.sample())
        done = term | trunc
        for i in range(2):
            # SAME_STEP resets inside the step: the finished episode's info is under "final_info"
            src = infos["final_info"] if mode == "same_step" and done[i] else infos
            if src.get("_rdino/shaping", np.zeros(2, bool))[i]:  # NEXT_STEP: a reset step carries no reward
                shaped[i] += src["rdino/base_reward"][i] + src["rdino/shaping"][i]
            if "episode" in src and src["_episode"][i]:
                episodes.append((src["episode"]["r"][i], shaped[i], src["episode"]["l"][i]))
                shaped[i] = 0.0
    assert len(episodes) >= 2
    for recorded, agent_reward, length in episodes:  # the agent's (shaped) reward, not Meta-World's own
        assert length == 500 and recorded == pytest.approx(agent_reward, rel=1e-4, abs=1e-4)
    envs.close()


def test_registered_env_carries_no_inner_episode_statistics():
    env = gym.make("RewardingDINO/drawer-open-sparse-v3", seed=0)
    e = env
    while hasattr(e, "env"):
        assert not isinstance(e, gym.wrappers.RecordEpisodeStatistics)
        e = e.env
    env.close()


def test_shaped_ids_document_and_warn_about_their_head_coverage():
    import json

    from rewarding_dino_gym.hub.load import shipped_coverage
    from rewarding_dino_gym.hub.registry import PACKAGE_WEIGHTS
    from rewarding_dino_gym.shaping.pbrs import OutsideTrainingWarning

    reg = json.loads((PACKAGE_WEIGHTS / "registry.json").read_text())
    default_tasks = reg["models"][reg["default"]]["tasks"]
    covered = sorted({t for tasks in shipped_coverage().values() for t in tasks})
    assert len(default_tasks) == 24 and set(default_tasks) <= set(covered)  # the paper's Meta-World tasks
    doc = gym.spec("RewardingDINO/drawer-open-v3").entry_point.__doc__
    assert "drawer-open-v3" in doc and reg["default"] in doc and "NO shipped head" not in doc
    uncovered = gym.spec("RewardingDINO/bin-picking-v3").entry_point.__doc__
    assert "NO shipped head was trained on bin-picking-v3" in uncovered
    with pytest.warns(OutsideTrainingWarning, match="NO shipped head was trained on bin-picking-v3"):
        gym.make("RewardingDINO/bin-picking-v3")
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error", OutsideTrainingWarning)
        gym.make("RewardingDINO/coffee-push-v3").reset(seed=0)  # a task the default head knows: no warning


def test_encoder_weights_point_a_head_at_this_machines_copy(tmp_path, text_encoder):
    """A head records where its encoder weights were; gym.make(id, encoder_weights=...) finds them elsewhere, and
    the fingerprint still refuses weights that are not the ones it was trained on."""
    import shutil
    import warnings

    from safetensors.torch import save_file

    from rewarding_dino_gym.model.encoders import ImageEncoder
    from rewarding_dino_gym.model.reward_model import EncoderMismatchError, RewardModel
    from tests.conftest import TINY, tiny_config

    def weights_file(path, seed):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            enc = ImageEncoder(weights="random", image_size=32, seed=seed, model_kwargs=TINY)
        save_file({k: v.contiguous() for k, v in enc.model.state_dict().items()}, str(path))

    weights_file(tmp_path / "trained_on.safetensors", seed=7)
    weights_file(tmp_path / "other.safetensors", seed=8)
    enc = ImageEncoder(weights=str(tmp_path / "trained_on.safetensors"), image_size=32, model_kwargs=TINY)
    model = RewardModel.from_config(tiny_config(encoder_weights=enc.weights), image_encoder=enc,
                                    text_encoder=text_encoder)
    model.score([np.zeros((1, 32, 32, 3), np.uint8)] * 2, "close the window")
    model.save_pretrained(tmp_path / "head")
    moved = tmp_path / "elsewhere.safetensors"
    shutil.move(tmp_path / "trained_on.safetensors", moved)  # another machine: the recorded path is gone
    with pytest.raises(FileNotFoundError, match="does not exist"):
        gym.make("RewardingDINO/window-close-v3", head=str(tmp_path / "head"), seed=0)
    env = gym.make("RewardingDINO/window-close-v3", head=str(tmp_path / "head"), encoder_weights=str(moved),
                   seed=0, precision="fp32")
    env.reset(seed=0)
    assert np.isfinite(env.step(env.action_space.sample())[1])
    env.close()
    with pytest.raises(EncoderMismatchError, match="exact weights it was trained on"):
        gym.make("RewardingDINO/window-close-v3", head=str(tmp_path / "head"),
                 encoder_weights=str(tmp_path / "other.safetensors"), seed=0)


# a user's own task (the point mass of tests/tasks/test_task_spec.py), registered by register_task; its own name,
# so that it cannot clash with another test's spec in this process
USER_TASK = {
    "name": "point-reach-respec", "env": "tests.fake_envs:PointMassEnv", "env_kwargs": {"max_steps": 40},
    "seed_kwarg": None, "prompts": ["reach the green ball"], "label": "tests.fake_envs:point_progress",
    "success": "tests.fake_envs:point_near_goal", "tcp": "body:hand", "cameras": ["gripperPOV", "corner"],
}


# a user's task whose env is a registered gymnasium id (CartPole's make wraps it in TimeLimit, OrderEnforcing and
# PassiveEnvChecker): only its dense id, as CartPole has no success for the sparse one
GYM_ID_TASK = {"name": "cart-respec", "env": "CartPole-v1", "prompts": ["balance the pole"]}


def _id(name):
    """``name``, or for ``"user:<reward>"`` / ``"gym-id:<reward>"`` that id of USER_TASK / GYM_ID_TASK (registered
    on first use; again: a no-op)."""
    from rewarding_dino_gym.registration import env_id, register_task
    from rewarding_dino_gym.tasks.spec import TaskSpec

    kind, _, reward = name.partition(":")
    task = {"user": USER_TASK, "gym-id": GYM_ID_TASK}.get(kind)
    if task is None:
        return name
    register_task(TaskSpec.from_dict(task))
    return env_id(task["name"], reward=reward)


def _chain(env):
    """The wrapper classes from the outside in, down to the unwrapped env's."""
    names = []
    while True:
        names.append(type(env).__name__)
        if not isinstance(env, gym.Wrapper):
            return names
        env = env.env


def _rollout(env, steps, seed=1):
    obs, _ = env.reset(seed=seed)
    out = [obs]
    for t in range(steps):
        discrete = isinstance(env.action_space, gym.spaces.Discrete)
        action = t % 2 if discrete else np.full(env.action_space.shape, 0.5 if t % 2 else -0.5, np.float32)
        obs, reward, terminated, truncated, _ = env.step(action)
        out += [obs, reward, terminated, truncated]
    return out


SPEC_CASES = [
    ("RewardingDINO/window-close-v3", {"potential": "analytic"}), ("RewardingDINO/window-close-sparse-v3", {}),
    ("RewardingDINO/window-close-dense-v3", {}), ("RewardingDINO/pick-cube-sparse-v0", {}),
    ("user:sparse", {}), ("user:dense", {}),  # its shaped id has no analytic potential: the learned test's
    ("gym-id:dense", {}),
]


@pytest.mark.parametrize("env_id_, kwargs", SPEC_CASES)
def test_spec_is_the_registered_id_and_remakes_the_same_env(env_id_, kwargs):
    """``env.spec`` is the id's (not the inner Meta-World env's), with the make kwargs, as for gymnasium's ids; and
    ``gym.make(env.spec)`` / ``env.spec.make()`` give the same wrapper stack and the same steps as the id."""
    env_id_ = _id(env_id_)
    env = gym.make(env_id_, seed=3, **kwargs)
    assert env.spec.id == env_id_ and env.unwrapped.spec.id == env_id_
    assert env.spec.kwargs == {**gym.spec(env_id_).kwargs, "seed": 3, **kwargs}
    assert env.spec.max_episode_steps == gym.spec(env_id_).max_episode_steps
    assert _chain(env).count("TimeLimit") == (env.spec.max_episode_steps is not None)  # at most gymnasium's one
    assert "RecordEpisodeStatistics" not in _chain(env) and _chain(env).count("OrderEnforcing") == 1
    expected = _rollout(env, 3)
    for again in (gym.make(env.spec), env.spec.make()):
        assert str(again) == str(env) and _chain(again) == _chain(env) and again.spec == env.spec
        for a, b in zip(_rollout(again, 3), expected, strict=True):
            assert np.array_equal(a, b)
        again.close()
    env.close()


@pytest.mark.parametrize("env_id_", ["RewardingDINO/window-close-v3", "user:shaped"])
def test_spec_of_the_learned_default_head_remakes_the_same_env(env_id_):
    """The shaped id with its default (learned) potential: the spec records the head by reference and remakes the
    same stack and rewards (the user's task is outside the head's training tasks: it warns, and works)."""
    from rewarding_dino_gym.shaping.pbrs import OutsideTrainingWarning

    env_id_ = _id(env_id_)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", OutsideTrainingWarning)
        env = gym.make(env_id_, seed=3)
    assert env.spec.id == env_id_ and env.spec.kwargs == {"seed": 3}
    again = env.spec.make()
    assert str(again) == str(env) and _chain(again) == _chain(env)
    for a, b in zip(_rollout(again, 1), _rollout(env, 1), strict=True):
        assert np.array_equal(a, b)
    again.close()
    env.close()


@pytest.mark.parametrize("env_id_", ["RewardingDINO/window-close-sparse-v3", "user:sparse", "gym-id:dense"])
def test_max_episode_steps_gives_one_time_limit(env_id_):
    """``gym.make(id, max_episode_steps=N)``: gymnasium's one TimeLimit with N (no inner Meta-World/CartPole one
    left to end episodes first), kept by ``env.spec.make()``."""
    env_id_ = _id(env_id_)
    env = gym.make(env_id_, seed=0, max_episode_steps=3)
    limits = []
    e = env
    while isinstance(e, gym.Wrapper):
        limits += [e._max_episode_steps] if isinstance(e, gym.wrappers.TimeLimit) else []
        e = e.env
    assert limits == [3] and env.spec.max_episode_steps == 3
    truncated = _rollout(env, 3)[4::4]  # each step adds obs, reward, terminated, truncated
    assert truncated == [False, False, True]
    again = env.spec.make()
    assert _chain(again).count("TimeLimit") == 1 and again.spec.max_episode_steps == 3
    again.close()
    env.close()


def test_ids_are_registered_with_their_envs_own_limit():
    """The ids' registered limit (gymnasium's TimeLimit around the id) is the limit their env had inside:
    Meta-World's own episode length, the plain pick-cube id's, a user's gymnasium id's."""
    from metaworld.sawyer_xyz_env import SawyerXYZEnv

    assert gym.spec("RewardingDINO/window-close-v3").max_episode_steps == SawyerXYZEnv.max_path_length == 500
    assert gym.spec("RewardingDINO/window-close-sparse-v3").max_episode_steps == 500
    assert gym.spec("RewardingDINO/pick-cube-v0").max_episode_steps == gym.spec(
        "RewardingDINO/FrankaPickCube-v0").max_episode_steps
    assert gym.spec(_id("user:shaped")).max_episode_steps is None  # the point mass ends its episodes itself
    assert gym.spec(_id("gym-id:dense")).max_episode_steps == gym.spec("CartPole-v1").max_episode_steps
