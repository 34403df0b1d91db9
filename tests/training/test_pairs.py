"""Pair sampling: never cross-task/prompt/camera or near-equal pairs; every source orients pairs correctly."""

from __future__ import annotations

import numpy as np
import pytest

from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.tasks.catalogue import task_info
from rewarding_dino_gym.training.pairs import (
    AnalyticRewardSource,
    DemoOrderSource,
    PairSampler,
    PreferenceFileSource,
    SparseSuccessSource,
    task_prompts,
)
from tests.synthetic import TASKS, write_fake_dataset


@pytest.fixture(scope="module")
def ds(tmp_path_factory):
    return Dataset(write_fake_dataset(tmp_path_factory.mktemp("ds"), episodes=4, steps=30))


def sampler_for(ds, source, second=("corner", "corner2")):
    prompts, per_task = task_prompts(list(TASKS))
    rows = {ti: ds.task_rows(t) for ti, t in enumerate(TASKS)}
    return PairSampler(source, ds.index["task"], rows, per_task, list(second)), prompts


def test_analytic_pairs_are_within_task_prompt_camera_and_ordered(ds):
    ix = ds.index
    sampler, prompts = sampler_for(ds, AnalyticRewardSource(ix["reward_norm"]))
    b = sampler.sample(5000, np.random.default_rng(0))
    assert np.all(ix["task"][b.better] == ix["task"][b.worse])  # same task
    assert np.all(ix["task"][b.better] == b.task)
    for k in range(0, 5000, 97):  # the prompt is a training prompt of the pair's task
        task, prompt = prompts[b.prompt[k]]
        assert task == TASKS[b.task[k]] and prompt in task_info(task).prompts
        assert prompt not in task_info(task).held_out_prompts
    assert set(np.unique(b.second_view)) == {0, 1}  # one second view per pair, from the alternatives
    dr = ix["reward_norm"][b.better] - ix["reward_norm"][b.worse]
    assert dr.min() >= 0.01
    assert len(np.unique(ix["traj"][b.better] != ix["traj"][b.worse])) == 2  # cross-trajectory pairs occur
    assert set(np.unique(b.task)) == {0, 1}


def test_sparse_pairs_prefer_success(ds):
    succ = ds.index["success"].astype(bool)
    sampler, _ = sampler_for(ds, SparseSuccessSource(succ))
    b = sampler.sample(2000, np.random.default_rng(1))
    assert succ[b.better].all() and not succ[b.worse].any()


def test_demo_pairs_prefer_later_expert_frames_before_success(ds):
    ix = ds.index
    src = DemoOrderSource(ix["traj"], ix["step"], ix["policy"], ix["success"].astype(bool))
    sampler, _ = sampler_for(ds, src)
    b = sampler.sample(2000, np.random.default_rng(2))
    assert np.all(ix["traj"][b.better] == ix["traj"][b.worse])
    assert np.all(ix["policy"][b.better] == 1)
    assert np.all(ix["step"][b.better] > ix["step"][b.worse])
    for r in b.better[:200]:  # never past the trajectory's first success
        traj = ix["traj"] == ix["traj"][r]
        first = ix["step"][traj & ix["success"].astype(bool)].min()
        assert ix["step"][r] <= first


def test_preference_file_pairs(ds, tmp_path):
    ix = ds.index
    path = tmp_path / "prefs.csv"
    path.write_text("a_shard,a_frame,b_shard,b_frame,label\n0,3,0,5,1\n1,2,1,9,-1\n0,1,0,2,0\n")
    src = PreferenceFileSource(path, ix["shard"], ix["frame"])
    row = {(int(s), int(f)): i for i, (s, f) in enumerate(zip(ix["shard"], ix["frame"]))}
    assert list(zip(src.better, src.worse)) == [(row[0, 3], row[0, 5]), (row[1, 9], row[1, 2])]
    assert ds.shards[0].task == ds.shards[1].task
    b, w = src.sample(ds.task_rows(ds.shards[0].task), 50, np.random.default_rng(0))
    assert set(zip(b, w)) == {(row[0, 3], row[0, 5]), (row[1, 9], row[1, 2])}
    path.write_text("a_shard,a_frame,b_shard,b_frame,label\n0,3,0,999,1\n")
    with pytest.raises(ValueError, match="prefs.csv:2: unknown frame"):
        PreferenceFileSource(path, ix["shard"], ix["frame"])


def test_no_pairs_for_a_task_is_a_clear_error(tmp_path):
    ds = Dataset(write_fake_dataset(tmp_path, episodes=2, steps=10, constant_reward_task=TASKS[1]))
    with pytest.raises(ValueError, match=r"no strictly ordered pairs for task index\(es\) \[1\]"):
        sampler_for(ds, AnalyticRewardSource(ds.index["reward_norm"]))
    with pytest.raises(ValueError, match="no second view"):
        sampler_for(ds, SparseSuccessSource(ds.index["step"] > 5), second=())


def test_policy_share_fixes_the_share_of_saved_policy_frames(tmp_path):
    ds = Dataset(write_fake_dataset(tmp_path, episodes=4, steps=30, saved_policy_episodes=1))
    ix = ds.index
    rows = ds.task_rows(TASKS[0])
    kinds = ix["policy"][rows]
    assert 0 < (kinds == 2).mean() < 0.3  # few policy rows: uniform draws would pick them rarely
    weighted = AnalyticRewardSource(ix["reward_norm"], 0.0, ix["policy"], 0.5)  # min_delta 0: no rejection
    drawn = np.concatenate(weighted.sample(rows, 20000, np.random.default_rng(0)))
    assert abs((ix["policy"][drawn] == 2).mean() - 0.5) < 0.01  # 40,000 draws: 4 sigma of the share is 0.01
    for group in (drawn[ix["policy"][drawn] == 2], drawn[ix["policy"][drawn] != 2]):  # uniform within a group
        counts = np.unique(group, return_counts=True)[1]
        assert counts.std() < 4 * np.sqrt(counts.mean())
    # rows without policy frames draw exactly the pairs the uniform source draws
    plain = rows[kinds != 2]
    np.testing.assert_array_equal(weighted.sample(plain, 500, np.random.default_rng(1)),
                                  AnalyticRewardSource(ix["reward_norm"], 0.0).sample(plain, 500,
                                                                                      np.random.default_rng(1)))
    with pytest.raises(ValueError, match=r"policy_share must be in \(0, 1\), got 1.0"):
        AnalyticRewardSource(ix["reward_norm"], 0.0, ix["policy"], 1.0)
    with pytest.raises(ValueError, match="policy_share needs policy"):
        AnalyticRewardSource(ix["reward_norm"], 0.0, None, 0.5)
