"""tasks.factory: Meta-World envs built with memoised MT1 variants are the envs Meta-World itself builds."""

from __future__ import annotations

import gymnasium as gym
import metaworld
import numpy as np
import pytest

from rewarding_dino_gym.tasks import factory
from rewarding_dino_gym.tasks.factory import make_metaworld_env


def _trajectory(env, seed: int, steps: int = 5) -> np.ndarray:
    obs = [env.reset(seed=seed)[0]]
    env.action_space.seed(seed)
    obs += [env.step(env.action_space.sample())[0] for _ in range(steps)]
    return np.stack(obs)


@pytest.mark.parametrize("seed", [0, 3])
def test_memoised_variants_are_metaworlds_own_and_give_the_same_episodes(seed):
    task = "drawer-open-v3"
    assert list(factory._mt1_variants(task, seed)) == metaworld.MT1(task, seed=seed).train_tasks
    plain = factory.MetaWorldSeeding(factory.without_episode_statistics(gym.make(
        "Meta-World/MT1", env_name=task, seed=seed, terminate_on_success=False, disable_env_checker=True)))
    ours = make_metaworld_env(task, seed=seed)
    for s in (seed, 11):
        np.testing.assert_array_equal(_trajectory(ours, s), _trajectory(plain, s))
    # unseeded resets continue the make's stream the same way, too
    np.testing.assert_array_equal(make_metaworld_env(task, seed=seed).reset()[0],
                                  factory.MetaWorldSeeding(gym.make("Meta-World/MT1", env_name=task, seed=seed,
                                                                    disable_env_checker=True)).reset()[0])


def test_a_second_make_reuses_the_variants_and_leaves_metaworld_as_it_was(monkeypatch):
    built = []
    real = metaworld._make_tasks
    monkeypatch.setattr(metaworld, "_make_tasks", lambda *a, **k: built.append(a) or real(*a, **k))
    factory._mt1_variants.cache_clear()
    make_metaworld_env("window-close-v3", seed=5)
    make_metaworld_env("window-close-v3", seed=5)
    assert len(built) == 1 and metaworld.MT1 is factory._MT1
    with pytest.raises(TypeError):  # a failing make restores Meta-World's own MT1 as well
        make_metaworld_env("window-close-v3", seed=5, no_such_argument=1)
    assert metaworld.MT1 is factory._MT1
    assert metaworld.MT1("window-close-v3", seed=5).train_tasks == list(factory._mt1_variants("window-close-v3", 5))
