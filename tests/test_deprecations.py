"""0.2's names that 0.3 renamed or moved keep working for one release, each with a DeprecationWarning naming its
new home (attributed to the caller's line, so Python's default filters show it); 0.1's are gone, as announced."""

from __future__ import annotations

import importlib
import subprocess
import sys
import textwrap
import warnings

import gymnasium as gym
import numpy as np
import pytest

import rewarding_dino_gym
from rewarding_dino_gym._deprecated import MOVED_MODULES, PKG
from rewarding_dino_gym.cli.main import main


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


@pytest.mark.parametrize(("name", "home"), [("make_shaped", "rewarding_dino_gym.make.make_shaped"),
                                            ("model_for_task", "rewarding_dino_gym.hub.load.model_for_task"),
                                            ("load_model", "rewarding_dino_gym.hub.load.load_head"),
                                            ("default_prompt", "rewarding_dino_gym.tasks.catalogue.default_prompt"),
                                            ("shipped_weights", "rewarding_dino_gym.hub.registry.shipped_head")])
def test_names_moved_out_of_the_registration_forward_with_a_warning(name, home):
    from rewarding_dino_gym import registration

    module, _, attr = home.rpartition(".")
    with pytest.warns(DeprecationWarning, match=rf"registration\.{name} is deprecated.*use {home}$"):
        assert getattr(registration, name) is getattr(importlib.import_module(module), attr)
    with pytest.raises(AttributeError, match="no attribute 'no_such_name'"):
        registration.no_such_name  # noqa: B018


def test_0_1_names_are_gone():
    for name in ("make_shaped_vector", "make_shaped_vec_env", "make_shaped_vector_env", "make_shaped_torchrl_env"):
        with pytest.raises(AttributeError):
            getattr(rewarding_dino_gym, name)
    for old in ("vec_shaping", "envs", "dinov3_weights"):
        sys.modules.pop(f"{PKG}.{old}", None)
        with pytest.raises(ModuleNotFoundError):
            importlib.import_module(f"{PKG}.{old}")


def test_weights_kwarg_is_head_with_a_warning_on_the_users_line():
    kwargs = {"potential": "analytic", "seed": 0, "max_episode_steps": 3}
    with pytest.warns(DeprecationWarning, match=r"make_shaped\(weights=\.\.\.\) is deprecated.*head=") as rec:
        old = gym.make("RewardingDINO/window-close-v3", weights="unused-with-analytic", **kwargs)
    assert rec[0].filename == __file__  # the user's gym.make line, not gymnasium's or ours
    new = gym.make("RewardingDINO/window-close-v3", **kwargs)
    try:
        np.testing.assert_array_equal(old.reset(seed=3)[0], new.reset(seed=3)[0])
    finally:
        old.close()
        new.close()
    with pytest.raises(TypeError, match="pass head= only"):
        rewarding_dino_gym.make_shaped("window-close-v3", head="a", weights="b", potential="analytic")


def test_a_deprecation_is_shown_under_pythons_default_filters(tmp_path):
    """A DeprecationWarning shows by default only when attributed to __main__: a script using the old env var sees
    it."""
    script = tmp_path / "old.py"
    script.write_text(textwrap.dedent("""
        import os
        os.environ["RDINO_WEIGHTS"] = "rdino-surrogate-v2-s16d4-64m02-24task"
        from rewarding_dino_gym.hub.registry import default_head
        print(default_head())
    """))
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True,
                         env={k: v for k, v in __import__("os").environ.items() if k not in ("RDINO_HEAD",
                                                                                              "PYTHONWARNINGS")})
    assert "RDINO_WEIGHTS is deprecated" in out.stderr and "set $RDINO_HEAD" in out.stderr
    assert out.stdout.strip().endswith("rdino-surrogate-v2-s16d4-64m02-24task")


def test_renamed_cli_spellings_still_run_and_say_so(capsys):
    assert main(["weights", "list"]) == 0
    out = capsys.readouterr()
    assert "`rdino weights` is deprecated" in out.err and "use `rdino heads`" in out.err
    assert "rdino-surrogate-v2-s16d4-64m02-24task" in out.out
    from rewarding_dino_gym.cli.main import build_parser

    with pytest.warns(DeprecationWarning, match="--weights is deprecated.*use --encoder-weights"):
        args = build_parser(["embed"]).parse_args(["embed", "data", "--weights", "hub"])
    assert args.encoder_weights == "hub"
    embed_help = build_parser(["embed"])._subparsers._group_actions[0].choices["embed"].format_help()
    assert "--encoder-weights" in embed_help and "--weights" not in embed_help  # hidden from --help


def test_the_public_api_is_small_and_gym_make_needs_no_deprecated_name():
    assert len(rewarding_dino_gym.__all__) <= 32
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)
        env = gym.make("RewardingDINO/window-close-v3", potential="analytic", max_episode_steps=3)
        env.reset(seed=0)
        env.close()
