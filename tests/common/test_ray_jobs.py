"""Collection and embedding on a local Ray cluster write the same bytes as the local run."""

from __future__ import annotations

import numpy as np
import pytest

from rewarding_dino_gym.collect.collector import CollectConfig, collect
from rewarding_dino_gym.features.embed import EmbedConfig, embed
from rewarding_dino_gym.rendering.spec import RenderSpec
from tests.conftest import TINY

ray = pytest.importorskip("ray", reason="the [distributed] extra (CI installs it)")


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False,
             runtime_env={"env_vars": {"MUJOCO_GL": "egl", "HF_HUB_OFFLINE": "1"}})
    yield ray
    ray.shutdown()


def files_of(root):
    return {p.relative_to(root): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_ray_collect_and_embed_equal_local_bytes(tmp_path, local_ray):
    spec = RenderSpec(cameras=("gripperPOV", "corner"), width=32, height=32, jitter_pos=0.01, jitter_rot_deg=3.0)
    kw = dict(tasks=["drawer-open-v3", "button-press-topdown-v3"], random_episodes=1, expert_episodes=1,
              max_steps=6, render=spec, episodes_per_chunk=1, seed=3)
    collect(CollectConfig(out=tmp_path / "local", **kw), progress=False)
    collect(CollectConfig(out=tmp_path / "ray", ray=True, **kw), progress=False)
    local, remote = files_of(tmp_path / "local"), files_of(tmp_path / "ray")
    assert set(local) == set(remote) and len([p for p in local if p.suffix == ".npz"]) == 5  # 4 shards + index
    for path, data in local.items():
        assert remote[path] == data, f"{path} differs between the local and the Ray collection"

    ekw = dict(encoder_weights="random", encoder_kwargs=dict(TINY), batch_size=4, precision="fp32", device="cpu")
    a = embed(EmbedConfig(dataset=tmp_path / "local", out=tmp_path / "fa", **ekw), progress=False)
    b = embed(EmbedConfig(dataset=tmp_path / "local", out=tmp_path / "fb", ray=True, ray_workers=2, **ekw),
              progress=False)
    assert a.fingerprint == b.fingerprint and np.load(tmp_path / "fb" / "done.npy").all()
    for cam in a.cameras:
        ta, tb = (tmp_path / d / f"tokens_{cam}.npy" for d in ("fa", "fb"))
        assert np.abs(np.asarray(a.tokens[cam], np.float32)).sum() > 0
        assert ta.read_bytes() == tb.read_bytes(), f"tokens of {cam} differ between local and Ray embedding"
