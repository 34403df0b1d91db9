"""The task interface: a user's own MuJoCo env (the tiny point mass) through collect -> embed -> train -> shape,
and the catalogue's tasks as TaskSpec instances."""

from __future__ import annotations

import json

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

from rewarding_dino_gym.cli.main import main
from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.common.trust import UntrustedCodeError
from rewarding_dino_gym.registration import env_id, register_head_tasks, register_task
from rewarding_dino_gym.tasks.catalogue import catalogue, get_task, metaworld_v3_tasks
from rewarding_dino_gym.tasks.spec import TaskSpec
from tests.tolerances import assert_float32_close

POINT = {
    "name": "point-reach", "env": "tests.fake_envs:PointMassEnv", "env_kwargs": {"max_steps": 40},
    "seed_kwarg": None, "prompts": ["reach the green ball", "move to the green sphere"],
    "held_out_prompts": ["go to the green target"], "label": "tests.fake_envs:point_progress",
    "success": "tests.fake_envs:point_near_goal", "expert": "tests.fake_envs:PointMassExpert",
    "tcp": "body:hand", "action_repeat": 4, "cameras": ["gripperPOV", "corner"], "gripper_camera": "gripperPOV",
}


def test_catalogue_tasks_are_specs_and_round_trip():
    cat = catalogue()
    assert all(isinstance(s, TaskSpec) for s in cat.values())
    assert cat["pick-cube"].suite == "pick_cube" and cat["drawer-open-v3"].suite == "metaworld"
    for spec in cat.values():
        assert TaskSpec.from_dict(json.loads(json.dumps(spec.to_dict()))) == spec
    other = next(t for t in metaworld_v3_tasks() if t not in cat)  # a Meta-World task outside the catalogue
    assert get_task(other).env_kwargs == {"task": other}
    with pytest.raises(ValueError, match="unknown task 'no-such-task'.*task-file"):
        get_task("no-such-task")


@pytest.mark.parametrize("field, value, match", [
    ("prompts", [], "no prompts"), ("label", "dense", "label='dense'"), ("success", "done", "success='done'"),
    ("tcp", "hand", "tcp='hand'"), ("name", "a b", "without '/' or spaces"), ("split", "test", "split must be"),
    ("expert", "scripted", "expert='scripted'"),
])
def test_bad_spec_is_refused_naming_the_field(field, value, match):
    with pytest.raises(ValueError, match=match):
        TaskSpec.from_dict({**POINT, field: value})


def test_task_file_errors(tmp_path):
    with pytest.raises(FileNotFoundError, match="task file"):
        TaskSpec.from_file(tmp_path / "missing.json")
    (tmp_path / "bad.json").write_text(json.dumps({**POINT, "colour": "red"}))
    with pytest.raises(ValueError, match=r"bad.json.*unknown task-spec field\(s\) \['colour'\]"):
        TaskSpec.from_file(tmp_path / "bad.json")


def test_spec_signals_seeding_and_expert():
    spec = TaskSpec.from_dict(POINT)
    env = spec.make_env(seed=3)
    obs, info = env.reset(seed=3)
    assert info["success"] is False and np.array_equal(obs, spec.make_env(seed=3).reset(seed=3)[0])
    expert, successes = spec.make_expert(), []
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(expert.get_action(obs))
        successes.append(info["success"])
        # the label is the spec's callable (minus the distance), the reward stays the env's own
        assert info["rdino/label"] == pytest.approx(-np.linalg.norm(env.unwrapped.data.qpos[:2] - [0.5, 0.5]))
        assert 0 <= reward <= 1
        if truncated:
            break
    assert successes[-1] and not successes[0]  # the expert reaches the goal; the stricter test starts unmet
    assert np.allclose(spec.tcp_fn()(env), env.unwrapped.tcp_center)  # body:hand is where the env says it is


def test_registered_ids_follow_the_spec():
    spec = TaskSpec.from_dict({**POINT, "name": "point-reach-ids"})
    ids = register_task(spec)
    assert ids == [env_id("point-reach-ids", reward=r) for r in ("shaped", "sparse", "dense")]
    assert register_task(spec) == ids  # the same spec again: a no-op
    with pytest.raises(ValueError, match="another task named 'point-reach-ids'"):
        register_task(TaskSpec.from_dict({**POINT, "name": "point-reach-ids", "action_repeat": 2}))
    with pytest.raises(ValueError, match="catalogue/Meta-World task"):
        register_task(TaskSpec.from_dict({**POINT, "name": "drawer-open-v3"}))
    sparse, dense = gym.make(ids[1], seed=0), gym.make(ids[2], seed=0)
    obs, _ = sparse.reset(seed=0)
    dense.reset(seed=0)
    a = np.array([1.0, 1.0], np.float32)
    _, rs, *_, info_s = sparse.step(a)
    _, rd, *_, info_d = dense.step(a)
    assert rs == float(info_s["success"]) and rd == pytest.approx(info_d["rdino/label"]) and rd < 0


def test_own_env_through_collect_embed_train_and_shape(tmp_path):
    task_file = tmp_path / "point.json"
    task_file.write_text(json.dumps(POINT))
    ds, run = tmp_path / "data", tmp_path / "run"
    # the task's cameras replace collect's default ones; the gripper camera is jittered as for Meta-World
    assert main(["collect", "--out", str(ds), "--task-files", str(task_file), "--random-episodes", "3",
                 "--expert-episodes", "3", "--size", "32", "--max-steps", "40"]) == 0
    data = Dataset(ds)
    assert data.tasks == ["point-reach"] and data.cameras == ("gripperPOV", "corner")
    assert data.task_spec("point-reach") == TaskSpec.from_dict(POINT)  # recorded by value in dataset.json
    assert data.meta["action_repeat"] == {"point-reach": 4}
    # the recorded label is the spec's callable (negative distances), not the env's reward in [0, 1]
    assert (data.index["reward"] <= 0).all() and data.index["success"][data.index["policy"] == 1].any()
    assert main(["embed", str(ds), "--kept-only", "--encoder-kwargs", json.dumps({"depth": 1})]) == 0
    assert main(["train", str(ds / "features"), "--out", str(run), "--epochs", "4", "--pairs-per-epoch", "1024",
                 "--batch-size", "256", "--lr", "1e-3", "--device", "cpu"]) == 0
    cfg = json.loads((run / "best" / "config.json").read_text())
    assert cfg["training"]["tasks"] == ["point-reach"]
    assert TaskSpec.from_dict(cfg["training"]["task_specs"]["point-reach"]) == TaskSpec.from_dict(POINT)
    assert cfg["training"]["prompts"] == {"point-reach": POINT["prompts"]}
    # a fresh process would know the task only from the head: register what it recorded, then make the ids; the
    # spec names code outside the package (tests.fake_envs), so only once the user trusts the head (trust.py)
    with pytest.raises(UntrustedCodeError, match="tests.fake_envs:PointMassEnv"):
        register_head_tasks(run / "best")
    assert register_head_tasks(run / "best", trust_remote_code=True) == ["RewardingDINO/point-reach-v0"]
    env = gym.make("RewardingDINO/point-reach-v0", head=str(run / "best"), seed=0)
    check_env(env, skip_render_check=True)  # the shaped env itself (gymnasium's checker, then SB3's)
    sb3_check_env(env, warn=False)
    obs, info = env.reset(seed=0)
    expert = TaskSpec.from_dict(POINT).make_expert()
    phis, shaped, successes = [info["rdino/potential"]], 0.0, []
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(expert.get_action(obs))
        phis.append(info["rdino/potential"])
        shaped += reward - float(info["success"])
        successes.append(info["success"])
        if terminated or truncated:
            break
    assert any(successes)
    # PBRS telescopes: sum of (gamma*phi' - phi) * scale over the episode, from the recorded potentials
    gamma, scale = 0.99, 10.0
    expected = scale * sum(gamma * b - a for a, b in zip(phis[:-1], phis[1:]))
    assert shaped == pytest.approx(expected, rel=1e-4, abs=1e-4)
    # the vector id: sub-envs made from the spec by value, scored in one pass, equal to the single env
    envs = gym.make_vec("RewardingDINO/point-reach-v0", num_envs=2, head=str(run / "best"), seed=0)
    single = gym.make("RewardingDINO/point-reach-v0", head=str(run / "best"), seed=1)
    vobs, _ = envs.reset(seed=0)
    sobs, _ = single.reset(seed=1)
    assert np.allclose(vobs[1], sobs)
    action = np.array([[0.5, 0.5], [0.3, -0.2]], np.float32)
    _, vr, *_ = envs.step(action)
    _, sr, *_ = single.step(action[1])
    assert_float32_close(vr[1], sr, terms=2)  # batch 2 vs 1 in float32 (tests/tolerances.py); two potentials
    envs.close()


def test_a_spec_may_rotate_no_camera_but_must_name_one():
    """rotate180=() (robosuite's task files record it) means no view is flipped; cameras=() names no view."""
    spec = TaskSpec.from_dict({**POINT, "rotate180": []})
    spec.check_names()  # what rdino collect --task-files runs (TaskSpec.from_file)
    assert spec.rotate180 == ()
    with pytest.raises(ValueError, match=r"cameras=\[\] must be camera names"):
        TaskSpec.from_dict({**POINT, "cameras": []}).check_names()
    with pytest.raises(ValueError, match=r"rotate180=\[''\] must be camera names"):
        TaskSpec.from_dict({**POINT, "rotate180": [""]}).check_names()
