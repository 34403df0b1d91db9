"""Registered ids: shaped and sparse variants for every Meta-World v3 task, the module: prefix, errors."""

from __future__ import annotations

import subprocess
import sys

import gymnasium as gym
import numpy as np
import pytest

import rewarding_dino_gym  # noqa: F401


def test_every_v3_task_has_both_variants():
    from rewarding_dino_gym.registration import metaworld_v3_tasks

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
        gym.make("RewardingDINO/drawer-open-v3", weights=str(tmp_path / "nope"))
