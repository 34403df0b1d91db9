"""0.1's import paths and names keep working for one release, each with a DeprecationWarning naming its new home."""

from __future__ import annotations

import importlib
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest

import rewarding_dino_gym
from rewarding_dino_gym._deprecated import MOVED_MODULES, NAME_HOMES, PKG


def fresh_import(name: str):
    """Import ``name`` as if for the first time in this process (the warning fires on first import only)."""
    for key in [k for k in sys.modules if k == name or k.startswith(name + ".")]:
        del sys.modules[key]
    return importlib.import_module(name)


@pytest.mark.parametrize("old", sorted(MOVED_MODULES))
def test_old_module_paths_alias_the_new_modules_and_warn(old):
    new = importlib.import_module(f"{PKG}.{MOVED_MODULES[old]}")
    with pytest.warns(DeprecationWarning, match=rf"{PKG}\.{old} is deprecated.*use module {new.__name__}$"):
        alias = fresh_import(f"{PKG}.{old}")
    public = [n for n in dir(new) if not n.startswith("_")]
    assert public and all(getattr(alias, n) is getattr(new, n) for n in public)


@pytest.mark.parametrize("package", sorted(NAME_HOMES))
def test_old_same_named_modules_names_forward_from_their_subpackage(package):
    home = importlib.import_module(f"{PKG}.{NAME_HOMES[package]}")
    name = next(n for n in sorted(vars(home)) if not n.startswith("_") and getattr(home, n).__class__ is not type(sys)
                and getattr(getattr(home, n), "__module__", None) == home.__name__)
    sub = importlib.import_module(f"{PKG}.{package}")
    with pytest.warns(DeprecationWarning, match=rf"{PKG}\.{package}\.{name} is deprecated.*{home.__name__}\.{name}"):
        assert getattr(sub, name) is getattr(home, name)
    with pytest.raises(AttributeError):
        getattr(sub, "no_such_name")  # noqa: B009


def test_old_example_import_lines_still_work():
    for alias in ("vec_shaping", "pick_cube", "pick_cube.env"):  # aliases warn on their first import only
        sys.modules.pop(f"{PKG}.{alias}", None)
    with pytest.warns(DeprecationWarning):
        from rewarding_dino_gym.vec_shaping import PBRSVecEnvWrapper  # noqa: F401
    with pytest.warns(DeprecationWarning):
        from rewarding_dino_gym.model import RewardModel
    assert RewardModel is rewarding_dino_gym.RewardModel
    with pytest.warns(DeprecationWarning, match="rewarding_dino_gym.tasks.pick_cube.env"):
        from rewarding_dino_gym.pick_cube.env import PickCubeEnv
    assert PickCubeEnv is rewarding_dino_gym.PickCubeEnv


def test_renamed_functions_warn_and_build_what_the_new_ones_build():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DeprecationWarning)
        old_name = rewarding_dino_gym.make_shaped_vector
    kwargs = {"num_envs": 2, "potential": "analytic", "seed": 0, "max_episode_steps": 5}
    with pytest.warns(DeprecationWarning, match="make_shaped_vector is deprecated.*rewarding_dino_gym.make_shaped_vec"):
        old = old_name("window-close-v3", **kwargs)
    new = rewarding_dino_gym.make_shaped_vec("window-close-v3", **kwargs)
    try:
        o1, _ = old.reset(seed=3)
        o2, _ = new.reset(seed=3)
        np.testing.assert_array_equal(o1, o2)
        a = np.zeros((2, 4), np.float32)
        assert np.array_equal(old.step(a)[1], new.step(a)[1])
    finally:
        old.close()
        new.close()
    for name, replacement in (("make_shaped_vec_env", "PBRSVecEnvWrapper.from_env_fns"),
                              ("make_shaped_vector_env", "PBRSVectorWrapper.from_env_fns"),
                              ("make_shaped_torchrl_env", "PBRSTransform.from_env_fns")):
        fn = getattr(rewarding_dino_gym, name)
        assert name not in rewarding_dino_gym.__all__ and replacement in fn.__doc__
        with pytest.warns(DeprecationWarning, match=rf"{name} is deprecated.*{replacement}"):
            with pytest.raises(Exception):  # noqa: B017  (the warning comes first; the bad call then fails)
                fn()


def test_the_public_api_is_small_and_gym_make_needs_no_deprecated_name():
    assert len(rewarding_dino_gym.__all__) <= 30
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        env = gym.make("RewardingDINO/window-close-v3", potential="analytic", max_episode_steps=3)
        env.reset(seed=0)
        env.close()
