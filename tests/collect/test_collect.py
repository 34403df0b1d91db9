"""Collection: a tiny real Meta-World run, expert/random switching, kill-and-resume equals a clean run."""

from __future__ import annotations

import json

import numpy as np
import pytest

from rewarding_dino_gym.collect import collector as collect_mod
from rewarding_dino_gym.collect.collector import (
    CollectConfig,
    ExpertSwitchPolicy,
    RandomRepeatPolicy,
    collect,
    run_episode,
)
from rewarding_dino_gym.collect.dataset import Dataset, complete_shards
from rewarding_dino_gym.rendering.renderer import MultiViewRenderer
from rewarding_dino_gym.rendering.spec import RenderSpec
from tests.fake_envs import PointMassEnv, ScriptedSuccessEnv

TASK = "drawer-open-v3"
CAMS = ("gripperPOV", "corner")


def tiny_config(out, **kw):
    base = dict(out=out, tasks=[TASK], random_episodes=1, expert_episodes=1, max_steps=12, episodes_per_chunk=1,
                render=RenderSpec(cameras=CAMS, width=64, height=64, jitter_pos=0.01, jitter_rot_deg=3.0))
    return CollectConfig(**{**base, **kw})


@pytest.fixture(scope="module")
def tiny_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("ds")
    collect(tiny_config(root), progress=False)
    return Dataset(root)


def test_tiny_collection_fields(tiny_dataset):
    ds = tiny_dataset
    assert len(ds.shards) == 2 and ds.num_frames == 24
    ix = ds.index
    assert set(np.unique(ix["policy"])) == {0, 1}
    assert np.all(np.isfinite(ix["reward"])) and np.all((ix["reward"] >= 0) & (ix["reward"] <= 10))
    assert ix["reward_norm"].min() == 0.0 and ix["reward_norm"].max() == pytest.approx(1.0)
    assert np.all(np.abs(ix["tcp"]) < 2.0)  # metres, within the workspace
    assert list(ix["step"][:12]) == list(range(12)) and len(np.unique(ix["traj"])) == 2
    with np.load(ds.shards[1].path) as z:
        assert z["action"].shape == (12, 4) and z["state"].shape == (12, 39)
        assert np.all(np.abs(z["action"]) <= 1.0)
        assert z["ep_cam_jitter"].shape == (1, 6) and np.abs(z["ep_cam_jitter"][0, :3]).max() <= 0.01
        assert z["acting"].dtype == np.int8 and z["success"].dtype == bool
        # the TCP recorded is the env's tcp_center; the hand (state[:3]) sits ~0.045 m above it
        np.testing.assert_allclose(z["state"][:, 2] - z["tcp"][:, 2], 0.045, atol=0.02)
    for cam in CAMS:
        imgs = ds.load_images(1, cam)
        assert imgs.shape == (12, 64, 64, 3) and imgs.dtype == np.uint8 and imgs.std() > 5
    meta = json.loads((ds.root / "dataset.json").read_text())
    assert meta["render"]["cameras"] == list(CAMS) and meta["render"]["fast"] is True
    assert meta["action_repeat"][TASK] == 10


def test_random_policy_repeats_actions():
    rng = np.random.default_rng(0)
    pol = RandomRepeatPolicy(-np.ones(4), np.ones(4), n=3, rng=rng)
    acts = [pol(None, {})[0] for _ in range(9)]
    for k in range(3):
        assert all(np.array_equal(acts[3 * k], a) for a in acts[3 * k : 3 * k + 3])
    assert not np.array_equal(acts[0], acts[3])


def test_expert_switches_to_random_while_solved():
    class Expert:
        def get_action(self, obs):
            return np.full(4, 0.5)

    script = [False, False, True, True, False, True, False, False]
    env = ScriptedSuccessEnv(script)
    rand = RandomRepeatPolicy(-np.ones(4), np.ones(4), n=1, rng=np.random.default_rng(0))
    pol = ExpertSwitchPolicy(Expert(), rand, -np.ones(4), np.ones(4))

    class NoRender:
        def render(self, env):
            return []

    rec = run_episode(env, pol, NoRender(), max_steps=len(script), tcp_fn=lambda e: np.zeros(3))
    # who acts at step t depends on success after step t-1
    assert rec["acting"] == [1, 1, 1, 0, 0, 1, 0, 1]
    assert all(np.allclose(a, 0.5) for a, who in zip(rec["action"], rec["acting"]) if who == 1)


def test_kill_and_resume_equals_uninterrupted(tmp_path, monkeypatch):
    clean = tmp_path / "clean"
    collect(tiny_config(clean), progress=False)
    resumed = tmp_path / "resumed"
    real = collect_mod.collect_chunk
    calls = []

    def crash_on_second(config, task, chunk):
        calls.append(chunk)
        if len(calls) == 2:  # die mid-write: a partial shard under its temporary name
            tmp = resumed / "shards" / task / f"{chunk:05d}.tmp.npz"
            tmp.write_bytes(b"partial")
            raise KeyboardInterrupt
        return real(config, task, chunk)

    monkeypatch.setattr(collect_mod, "collect_chunk", crash_on_second)
    with pytest.raises(KeyboardInterrupt):
        collect(tiny_config(resumed), progress=False)
    assert [c for _, c, _ in complete_shards(resumed)] == [0]
    monkeypatch.setattr(collect_mod, "collect_chunk", real)
    stats = collect(tiny_config(resumed), progress=False)
    assert stats["collected_frames"] == 12  # only the missing chunk was redone
    assert not list(resumed.glob("shards/*/*.tmp.npz"))
    for (_, _, a), (_, _, b) in zip(complete_shards(clean), complete_shards(resumed), strict=True):
        with np.load(a) as za, np.load(b) as zb:
            assert za.files == zb.files
            for k in za.files:
                np.testing.assert_array_equal(za[k], zb[k], err_msg=k)
    ia, ib = Dataset(clean).index, Dataset(resumed).index
    for k in ia:
        np.testing.assert_array_equal(ia[k], ib[k], err_msg=k)


def test_resume_with_other_settings_is_refused(tmp_path):
    collect(tiny_config(tmp_path, random_episodes=1, expert_episodes=0), progress=False)
    with pytest.raises(ValueError, match="other settings.*random_episodes"):
        collect(tiny_config(tmp_path, random_episodes=2, expert_episodes=0), progress=False)


def test_bad_config():
    with pytest.raises(ValueError, match="no tasks"):
        CollectConfig(out="x", tasks=[])
    with pytest.raises(ValueError, match="nothing to collect"):
        CollectConfig(out="x", tasks=[TASK], random_episodes=0, expert_episodes=0)


def test_episode_on_generic_mujoco_env():
    env = PointMassEnv(max_steps=5)
    rand = RandomRepeatPolicy(env.action_space.low, env.action_space.high, 2, np.random.default_rng(1))
    r = MultiViewRenderer(RenderSpec(cameras=("gripperPOV", "corner"), width=32, height=32))
    rec = run_episode(env, rand, r, 10, tcp_fn=lambda e: e.unwrapped.tcp_center)
    assert len(rec["reward"]) == 5 and len(rec["images"][0]) == 2
