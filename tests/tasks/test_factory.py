"""tasks.factory: Meta-World envs built with memoised MT1 variants are the envs Meta-World itself builds, and they
declare goal bounds their observations keep (Meta-World's own are 0..0), so the env checkers pass."""

from __future__ import annotations

import warnings

import gymnasium as gym
import metaworld
import numpy as np
import pytest

from rewarding_dino_gym.tasks import factory
from rewarding_dino_gym.tasks.factory import GOAL_DIMS, GOAL_TOLERANCE, make_metaworld_env, metaworld_task_names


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


# goal_space fixes a goal dim (assembly's z), is a box of ±1e-4 around one goal (bin-picking), or is a broad box
# around goals placed from the object (drawer-open; another make seed, other variants)
GOAL_CASES = [("assembly-v3", 0), ("bin-picking-v3", 0), ("drawer-open-v3", 7)]


@pytest.mark.parametrize("task, seed", GOAL_CASES)
def test_observations_stay_in_the_declared_space_over_many_resets(task, seed):
    env = make_metaworld_env(task, seed=seed)
    space, metaworlds = env.observation_space, env.unwrapped.observation_space
    assert np.all(space.low[GOAL_DIMS] < space.high[GOAL_DIMS])  # no zero-width dim left
    outside_goal = np.r_[0:GOAL_DIMS.start]
    np.testing.assert_array_equal(space.low[outside_goal], metaworlds.low[outside_goal])
    np.testing.assert_array_equal(space.high[outside_goal], metaworlds.high[outside_goal])
    env.action_space.seed(seed)
    violated = 0
    for s in range(60):  # seeded resets pick among the make seed's 50 variants
        obs, _ = env.reset(seed=s)
        assert space.contains(obs), (s, obs[GOAL_DIMS])
        violated += not metaworlds.contains(obs)
        if s % 10 == 0:
            for _ in range(3):
                obs = env.step(env.action_space.sample())[0]
                assert space.contains(obs), (s, obs[GOAL_DIMS])
    assert violated == 60  # every observation carries the goal, outside Meta-World's own 0..0
    env.close()


def test_every_v3_task_declares_the_goal_bounds_metaworld_clips_its_steps_to():
    """All 50 tasks' declared spaces: the goal dims are Meta-World's own fully observable bounds (what its
    ``step`` clips observations to: the task's ``goal_space``), widened only where those have zero width."""
    names = metaworld_task_names()
    assert len(names) == 50
    for task in names:
        raw = metaworld.ALL_V3_ENVIRONMENTS[task]()
        try:
            ours = factory.metaworld_observation_space(raw)
            raw._partially_observable = False  # as MT1's set_task leaves it, and its space recomputed, as there
            raw.__dict__.pop("sawyer_observation_space", None)
            clip = raw.sawyer_observation_space  # what step() clips observations to
        finally:
            raw.close()
        low, high = ours.low[GOAL_DIMS], ours.high[GOAL_DIMS]
        fixed = clip.low[GOAL_DIMS] == clip.high[GOAL_DIMS]
        assert np.all(low < high), task
        np.testing.assert_array_equal(low, np.where(fixed, clip.low[GOAL_DIMS] - GOAL_TOLERANCE, clip.low[GOAL_DIMS]))
        np.testing.assert_array_equal(high, np.where(fixed, clip.high[GOAL_DIMS] + GOAL_TOLERANCE,
                                                     clip.high[GOAL_DIMS]))
        np.testing.assert_array_equal(ours.low[: GOAL_DIMS.start], clip.low[: GOAL_DIMS.start])


def test_goal_bounds_survive_spec_make():
    env = make_metaworld_env("drawer-open-v3", seed=3)
    again = env.spec.make()
    assert isinstance(again, factory.MetaWorldGoalBounds) and again.observation_space == env.observation_space
    assert again.observation_space.contains(again.reset(seed=0)[0])
    again.close()
    env.close()


def _observation_space_warnings(make) -> list[str]:
    """gymnasium's ``check_env`` on ``make()``'s env: the warnings that name the observation space."""
    from gymnasium.utils.env_checker import check_env

    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        env = make()
        check_env(env, skip_render_check=True)  # asserts that reset observations lie in the space
        env.close()
    return [str(w.message) for w in caught if "observation space" in str(w.message)]


# The only observation-space advice left: Meta-World declares its object dims ±inf, honestly (an object can leave
# the table), and gymnasium's check_env says infinite bounds are "probably" too wide.
INFINITE_BOUNDS = {"A Box observation space minimum value is -infinity. This is probably too low.",
                   "A Box observation space maximum value is infinity. This is probably too high."}


@pytest.mark.parametrize("make", [
    lambda: make_metaworld_env("assembly-v3"),  # a goal dim goal_space fixes: widened, no "values are equal"
    lambda: gym.make("RewardingDINO/drawer-open-sparse-v3"),  # a registered id
    lambda: gym.make("RewardingDINO/drawer-open-sparse-v3", disable_env_checker=False),  # + the passive checker
], ids=["factory", "id", "id-with-passive-checker"])
def test_gymnasium_check_env_gives_no_observation_space_warning(make):
    found = {m.replace("\x1b[33mWARN: ", "").replace("\x1b[0m", "") for m in _observation_space_warnings(make)}
    assert found <= INFINITE_BOUNDS, found  # nothing "not within the observation space", no equal bounds
