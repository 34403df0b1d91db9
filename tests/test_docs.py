"""The runnable docstring examples run (doctest), and every public class documents an example."""

from __future__ import annotations

import doctest
import importlib
import inspect

import pytest

import rewarding_dino_gym

DOCTEST_MODULES = ["head", "losses", "shaping", "model", "encoders", "render", "vec_shaping", "dataset", "embed",
                   "vector", "diagnostics", "compress", "pick_cube.env", "pick_cube.expert", "registration", "envs",
                   "sb3", "meshes"]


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
