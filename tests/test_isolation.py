"""The suite's autouse fixture (conftest.py): a test that leaks process-wide state fails or is undone."""

from __future__ import annotations

from pathlib import Path

import gymnasium as gym
import torch

pytest_plugins = ["pytester"]

CONFTEST = (Path(__file__).parent / "conftest.py").read_text()


def test_a_test_that_changes_the_thread_count_fails_and_the_next_runs_on_all_threads(pytester):
    threads = torch.get_num_threads()
    pytester.makeconftest(CONFTEST)
    pytester.makepyfile(test_leaky=f"""
import os, gymnasium as gym, numpy as np, torch

def test_a_leaks_everything():
    torch.set_num_threads(1)
    os.environ["RDINO_LEAK"] = "1"
    np.random.seed(123)
    gym.register("Leak/Leak-v0", entry_point="gymnasium.envs.classic_control:CartPoleEnv")

def test_b_sees_none_of_it():
    assert torch.get_num_threads() == {threads}
    assert "RDINO_LEAK" not in os.environ
    assert "Leak/Leak-v0" not in gym.registry
""")
    result = pytester.runpytest_inprocess("-p", "no:cacheprovider")
    result.assert_outcomes(passed=2, errors=1)  # test_a passes its body, then errors in the fixture's teardown
    result.stdout.fnmatch_lines(["*left torch.get_num_threads() at 1 (was *)*"])
    assert torch.get_num_threads() == threads and "Leak/Leak-v0" not in gym.registry
