"""A task's head loads once per process, says once that it is a surrogate head, and prints nothing."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap
import warnings

import pytest

from rewarding_dino_gym import SurrogateEncoderWarning, SurrogateHeadWarning
from rewarding_dino_gym.hub import load


def test_surrogate_heads_warn_once_per_process_and_loading_prints_nothing(tmp_path):
    """In a fresh process (the warning is once per process): gym.make, make_vec and make_shaped of the shipped
    surrogate head give one SurrogateHeadWarning, pointing at the user's line and the runbook; stdout and stderr
    carry nothing else (no "Loading weights" progress bar)."""
    script = tmp_path / "user.py"
    script.write_text(textwrap.dedent("""
        import warnings
        import gymnasium as gym
        import rewarding_dino_gym
        from rewarding_dino_gym import SurrogateHeadWarning, make_shaped

        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            env = gym.make("RewardingDINO/drawer-open-v3", max_episode_steps=2)
            envs = gym.make_vec("RewardingDINO/drawer-open-v3", num_envs=2, max_episode_steps=2)
            again = make_shaped("drawer-open-v3", max_episode_steps=2)
        surrogate = [w for w in caught if issubclass(w.category, SurrogateHeadWarning)]
        print(len(surrogate), surrogate[0].filename == __file__, surrogate[0].lineno)
        print(str(surrogate[0].message))
        print("others:", [w.category.__name__ for w in caught if w not in surrogate])
        env.close(); envs.close(); again.close()
    """))
    env = {k: v for k, v in os.environ.items() if k not in ("RDINO_HEAD", "RDINO_WEIGHTS", "PYTHONWARNINGS")}
    out = subprocess.run([sys.executable, str(script)], capture_output=True, text=True, check=True, env=env,
                         cwd=tmp_path)
    count, on_user_line, line = out.stdout.splitlines()[0].split()
    assert (count, on_user_line, line) == ("1", "True", "9")  # the gym.make line of the script
    message = out.stdout.splitlines()[1]
    assert "SURROGATE encoder" in message and "runbook" in message and "filterwarnings" in message
    assert out.stdout.splitlines()[2] == "others: []"
    assert "Loading weights" not in out.stderr and "it/s" not in out.stderr, out.stderr


def test_the_surrogate_head_warning_is_a_surrogate_encoder_warning_users_can_filter(monkeypatch):
    assert issubclass(SurrogateHeadWarning, SurrogateEncoderWarning) and issubclass(SurrogateHeadWarning, UserWarning)

    class Encoder:
        family = "dinov2"

    class Config:
        surrogate = True
        encoder = Encoder()

    class Model:
        config = Config()

    monkeypatch.setattr(load, "_WARNED_SURROGATE", set())
    with pytest.warns(SurrogateHeadWarning, match="'some-head' was trained on the seeded random-init SURROGATE "
                      "encoder, not pretrained DINOv2"):
        assert load.warn_if_surrogate(Model(), "some-head")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert not load.warn_if_surrogate(Model(), "some-head")  # said once
        Config.surrogate = False
        assert not load.warn_if_surrogate(Model(), "real-head")  # a DINOv3 head: nothing to say


def test_head_from_env_prefers_the_new_variable(monkeypatch):
    from rewarding_dino_gym.hub.registry import head_from_env

    monkeypatch.setenv("RDINO_WEIGHTS", "old")
    with pytest.warns(DeprecationWarning, match=r"\$RDINO_WEIGHTS is deprecated.*set \$RDINO_HEAD"):
        assert head_from_env() == "old"
    monkeypatch.setenv("RDINO_HEAD", "new")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert head_from_env() == "new"
