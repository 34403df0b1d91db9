"""The pick-cube Franka env: expert, reward, cameras, env checkers, registration, and the pipeline on it."""

from __future__ import annotations

import json
import warnings

import gymnasium as gym
import numpy as np
import pytest
from scipy.stats import kendalltau

import rewarding_dino_gym  # noqa: F401  (registers the ids)
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
from rewarding_dino_gym.rendering.spec import METAWORLD_CAMERAS, RenderSpec
from rewarding_dino_gym.tasks.pick_cube import PickCubeEnv, PickCubeExpert

SEEDS = range(12)
STEPS = 150  # the CPU presets' episode length: the expert must finish well inside it


@pytest.fixture(scope="module")
def env():
    e = PickCubeEnv()
    yield e
    e.close()


def _expert_episode(env, seed):
    expert = PickCubeExpert()
    obs, info = env.reset(seed=seed)
    rewards, first_success = [], None
    for t in range(STEPS):
        obs, r, terminated, truncated, info = env.step(expert.get_action(obs))
        assert not terminated and 0.0 <= r <= 1.0
        rewards.append(r)
        if info["success"] and first_success is None:
            first_success = t
    return np.array(rewards), first_success, info


def test_expert_solves_at_least_90_percent_and_reward_rises_along_it(env):
    solved, taus = 0, []
    for seed in SEEDS:
        rewards, first, info = _expert_episode(env, seed)
        solved += first is not None and bool(info["success"])  # solved, and still held at the end
        if first is not None:
            # up to success: afterwards collection hands over to the random policy, and the reward is flat at 1
            taus.append(kendalltau(np.arange(first + 1), rewards[:first + 1]).statistic)
            assert rewards[first] == 1.0
    assert solved / len(SEEDS) >= 0.9, solved
    assert min(taus) >= 0.8, np.round(taus, 3)


def test_reward_is_a_function_of_the_state(env):
    rng = np.random.default_rng(0)
    env.reset(seed=3)
    for _ in range(20):
        env.step(rng.uniform(-1, 1, 4))
    first = env.evaluate_state()
    again = env.evaluate_state(np.zeros(14), np.ones(4))  # obs/action ignored: nothing but the state counts
    assert first == again
    state = (env.data.qpos.copy(), env.data.qvel.copy())
    env.step(rng.uniform(-1, 1, 4))
    import mujoco

    env.data.qpos[:], env.data.qvel[:] = state
    mujoco.mj_forward(env.model, env.data)
    assert env.evaluate_state()[0] == first[0]


def test_success_needs_the_cube_at_the_goal_and_still(env):
    obs, info = env.reset(seed=5)
    assert info["success"] == 0.0 and info["cube_to_goal"] >= 0.1  # goals are drawn away from the cube
    rewards, first, info = _expert_episode(env, 5)
    assert info["cube_to_goal"] < 0.025 and info["cube_speed"] < 0.05 and info["grasp_success"] == 1.0


def test_gymnasium_and_sb3_env_checkers_pass_without_warnings():
    from gymnasium.utils.env_checker import check_env
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # outright: no warning either
        check_env(PickCubeEnv(), skip_render_check=True)
        # through gym.make (it sets the spec the render check needs), unwrapped as the checker expects
        check_env(gym.make("RewardingDINO/FrankaPickCube-v0", render_mode="rgb_array", width=32, height=32).unwrapped)
        sb3_check_env(PickCubeEnv(), warn=True)
        gym.make("RewardingDINO/FrankaPickCube-v0").reset(seed=0)  # with gymnasium's passive checker on


def _red_rows(frame):
    r, g, b = (frame[..., i].astype(int) for i in range(3))
    ys, _ = np.nonzero((r > 150) & (g < 80) & (b < 80))
    return ys


def test_cameras_render_non_blank_upright_frames():
    env = PickCubeEnv()
    cams = ("gripperPOV", "corner", "corner2", "corner3", "corner4", "topview")
    assert set(cams) <= set(METAWORLD_CAMERAS)  # Meta-World's names: one RenderSpec renders a mixed dataset
    renderer = MultiViewRenderer(RenderSpec(cameras=cams, width=64, height=64))  # default rotate180 rule
    renderer.check_cameras(env)
    env.reset(seed=0)
    on_table = renderer.render(env)
    for cam, f in zip(cams, on_table):
        assert f.shape == (64, 64, 3) and f.std() > 5, cam
        # the top view looks down past the hand, which hides the cube at the home pose
        assert cam == "topview" or _red_rows(f).size > 0, f"{cam} does not see the cube"
    # lift the cube straight up: in an upright scene view it moves up the image (smaller row index)
    import mujoco

    env.data.qpos[env._cube_qpos + 2] += 0.12
    mujoco.mj_forward(env.model, env.data)
    lifted = renderer.render(env)
    for cam, low, high in zip(cams[1:5], on_table[1:5], lifted[1:5]):
        assert _red_rows(high).mean() < _red_rows(low).mean() - 2, cam
    env.close()


def test_gripper_camera_jitter_applies(env):
    renderer = MultiViewRenderer(RenderSpec(cameras=("gripperPOV",), width=32, height=32, jitter_pos=0.01,
                                            jitter_rot_deg=3.0))
    env.reset(seed=0)
    before = renderer.render(env)[0]
    jitter = renderer.jitter_gripper_camera(env, np.random.default_rng(0))
    env.reset(seed=0)  # collection jitters before an episode's reset, which recomputes the camera pose
    jittered = renderer.render(env)[0]
    assert np.abs(jitter).max() > 0 and not np.array_equal(jittered, before)
    renderer.jitter_gripper_camera(env, np.random.default_rng(0))  # offsets never accumulate
    env.reset(seed=0)
    assert np.array_equal(renderer.render(env)[0], jittered)


def test_registered_ids_catalogue_and_analytic_potential():
    from rewarding_dino_gym.shaping.pbrs import OutsideTrainingWarning
    from rewarding_dino_gym.tasks.catalogue import task_info, training_tasks

    info = task_info("pick-cube")
    assert info.suite == "pick_cube" and len(info.prompts) == 4 and len(info.held_out_prompts) == 2
    assert "pick-cube" in training_tasks() and len(training_tasks()) == 25
    plain = gym.make("RewardingDINO/FrankaPickCube-v0")
    assert plain.spec.max_episode_steps == 500
    analytic = gym.make("RewardingDINO/pick-cube-v0", potential="analytic")
    sparse = gym.make("RewardingDINO/pick-cube-sparse-v0")
    for e in (plain, analytic, sparse):
        e.reset(seed=0)
    a = np.array([0.0, 0.0, -1.0, -1.0], np.float32)
    _, r_plain, *_ = plain.step(a)
    _, r_shaped, _, _, info = analytic.step(a)
    _, r_sparse, _, _, sinfo = sparse.step(a)
    assert r_sparse == 0.0 and sinfo["original_env_rew"] == pytest.approx(r_plain)
    assert info["original_env_rew"] == pytest.approx(r_plain) and np.isfinite(r_shaped)
    assert info["rdino/potential"] == pytest.approx(r_plain)  # phi = the normalised reward (reward_max 1)
    doc = gym.spec("RewardingDINO/pick-cube-v0").entry_point.__doc__
    assert "pick-cube" in doc and "shipped head" in doc
    with pytest.warns(OutsideTrainingWarning, match="pick-cube"):
        gym.make("RewardingDINO/pick-cube-v0")  # the shipped default head was not trained on pick-cube


def test_collect_embed_train_evaluate_on_pick_cube(tmp_path):
    from rewarding_dino_gym.cli.main import main
    from rewarding_dino_gym.collect.dataset import Dataset

    ds, run = tmp_path / "data", tmp_path / "run"
    common = ["--cameras", "gripperPOV", "corner", "--size", "32", "--max-steps", "60", "--workers", "1"]
    assert main(["collect", "--out", str(ds), "--tasks", "pick-cube", "--random-episodes", "2",
                 "--expert-episodes", "2", *common]) == 0
    data = Dataset(ds)
    assert data.tasks == ["pick-cube"] and data.num_frames == 4 * 60
    expert = data.index["policy"] == 1
    assert data.index["success"][expert].any()  # the expert solves inside the collection episodes
    assert main(["embed", str(ds), "--kept-only", "--encoder-kwargs", json.dumps({"depth": 1})]) == 0
    assert main(["train", str(ds / "features"), "--out", str(run), "--epochs", "3",
                 "--pairs-per-epoch", "1024", "--batch-size", "256", "--lr", "1e-3", "--device", "cpu"]) == 0
    cfg = json.loads((run / "best" / "config.json").read_text())
    assert cfg["training"]["tasks"] == ["pick-cube"]
    eval_ds = tmp_path / "eval"
    assert main(["collect", "--out", str(eval_ds), "--tasks", "pick-cube", "--random-episodes", "1",
                 "--expert-episodes", "1", "--seed", "1", *common]) == 0
    assert main(["evaluate", str(run / "best"), str(eval_ds), "--out", str(tmp_path / "report"),
                 "--pairs-per-task", "500"]) == 0
    report = json.loads((tmp_path / "report" / "report.json").read_text())
    assert report["trained_tasks"] == ["pick-cube"] and 0.0 <= report["overall"]["accuracy"] <= 1.0
    # offline scoring of a recorded expert episode (the sim-to-real path), rendered at another resolution
    env, expert = PickCubeEnv(), PickCubeExpert()
    renderer = MultiViewRenderer(RenderSpec(cameras=("gripperPOV", "corner"), width=48, height=48))
    obs, _ = env.reset(seed=7)
    frames = []
    for _ in range(10):
        obs, *_ = env.step(expert.get_action(obs))
        frames.append(renderer.render(env))
    np.savez(tmp_path / "episode.npz", gripperPOV=np.stack([f[0] for f in frames]),
             corner=np.stack([f[1] for f in frames]))
    assert main(["score", str(run / "best"), str(tmp_path / "episode.npz"), "--prompt", "lift the cube to the goal",
                 "--out", str(tmp_path / "scored.csv")]) == 0
    rows = (tmp_path / "scored.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 10 and (tmp_path / "scored.png").is_file()
