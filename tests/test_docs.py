"""The runnable docstring examples run (doctest), and every public class documents an example."""

from __future__ import annotations

import doctest
import importlib
import inspect

import pytest

import rewarding_dino_gym

DOCTEST_MODULES = ["head", "losses", "shaping", "model", "encoders", "render", "vec_shaping", "dataset", "embed",
                   "vector", "diagnostics", "compress", "pick_cube.env", "pick_cube.expert", "registration", "envs",
                   "sb3", "meshes", "task_spec", "tasks"]


@pytest.mark.parametrize("name", DOCTEST_MODULES)
def test_docstring_examples_run(name):
    mod = importlib.import_module(f"rewarding_dino_gym.{name}")
    result = doctest.testmod(mod, optionflags=doctest.ELLIPSIS)
    assert result.failed == 0


def test_public_classes_have_examples():
    missing = []
    for name in rewarding_dino_gym.__all__:
        obj = getattr(rewarding_dino_gym, name)
        if inspect.isclass(obj) and not issubclass(obj, Exception) and "Example" not in (obj.__doc__ or ""):
            missing.append(name)
    assert missing == []


def test_cli_imports_only_the_stage_it_runs():
    """``rdino --help`` imports no stage and no torch; ``rdino collect --help`` does not load the encoders."""
    import subprocess
    import sys

    code = ("import sys; from rewarding_dino_gym.cli.main import main\n"
            "try:\n    main(sys.argv[1:])\nexcept SystemExit:\n    pass\n"
            "print('MODULES', 'torch' in sys.modules, 'rewarding_dino_gym.training.loop' in sys.modules, "
            "'rewarding_dino_gym.collect.collector' in sys.modules)")
    cases = ((["--help"], "MODULES False False False"), (["collect", "--help"], "MODULES False False True"))
    for argv, expect in cases:
        out = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=120)
        assert expect in out.stdout, (argv, out.stdout[-500:], out.stderr[-1500:])
