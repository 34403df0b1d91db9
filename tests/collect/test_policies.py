"""Collecting the states a saved policy visits (rdino collect --policies TASK=REF --policy-episodes N)."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from rewarding_dino_gym.collect.collector import CollectConfig, collect
from rewarding_dino_gym.collect.dataset import Dataset
from rewarding_dino_gym.collect.policies import PolicySource, parse_policies
from rewarding_dino_gym.common.checksums import sha256
from rewarding_dino_gym.rendering.spec import RenderSpec
from rewarding_dino_gym.tasks.spec import TaskSpec
from tests.fake_envs import PointMassEnv
from tests.tasks.test_task_spec import POINT

CAMS = ("gripperPOV", "corner")


@pytest.fixture(scope="module")
def ppo_zip(tmp_path_factory):
    """An (untrained) SB3 PPO checkpoint of the point-mass env: what a grid run's checkpoint is, in small."""
    from stable_baselines3 import PPO

    path = tmp_path_factory.mktemp("ppo") / "ppo_point.zip"
    PPO("MlpPolicy", PointMassEnv(max_steps=40), n_steps=64, batch_size=32, seed=0, device="cpu").save(path)
    return path


def config(out, ppo_zip, **kw):
    spec = TaskSpec.from_dict(POINT)
    base = dict(out=out, tasks=[spec.name], specs={spec.name: spec}, random_episodes=1, expert_episodes=1,
                policies=[f"{spec.name}={ppo_zip}", f"{spec.name}=tests.fake_envs:PointMassExpert"],
                policy_episodes=3, max_steps=30, episodes_per_chunk=2,
                render=RenderSpec(cameras=CAMS, width=32, height=32))
    return CollectConfig(**{**base, **kw})


def test_policy_episodes_are_recorded_with_their_source(tmp_path, ppo_zip):
    out = tmp_path / "ds"
    collect(config(out, ppo_zip), progress=False)
    ds = Dataset(out)
    meta = json.loads((out / "dataset.json").read_text())
    assert meta["policy_episodes"] == 3 and meta["policy_fraction"] == {"point-reach": 0.6}
    sb3, own = meta["policies"]["point-reach"]
    rel = Path(os.path.relpath(ppo_zip, out)).as_posix()  # relative to the dataset: no machine's path
    assert sb3 == {"ref": f"sb3:PPO:{rel}", "file": "ppo_point.zip", "sha256": sha256(ppo_zip)}
    assert own == {"ref": "tests.fake_envs:PointMassExpert"}
    ix = ds.index
    kinds = {int(e): int(ix["policy"][ix["episode"] == e][0]) for e in np.unique(ix["episode"])}
    assert kinds == {0: 0, 1: 1, 2: 2, 3: 2, 4: 2}  # random, expert, then the saved policies in turns
    policy_rows = ix["policy"] == 2
    assert ix["acting"][policy_rows].any()  # the saved policy acted (switching to random only while solved)
    stats = json.loads((out / "stats.json").read_text())["tasks"]["point-reach"]
    assert stats["episodes"] == {"random": 1, "expert": 1, "policy": 3}
    assert 0.0 <= stats["policy_success_rate"] <= 1.0
    own_rows = ix["episode"] == 3  # sources take turns: episodes 2 and 4 the checkpoint, 3 the scripted one
    assert ix["acting"][own_rows][0] == 1  # PointMassExpert acts from the first step until success


def test_a_changed_checkpoint_refuses_to_resume(tmp_path, ppo_zip):
    out = tmp_path / "ds"
    collect(config(out, ppo_zip, policy_episodes=1, policies=[f"point-reach={ppo_zip}"]), progress=False)
    changed = tmp_path / "other.zip"
    changed.write_bytes(ppo_zip.read_bytes() + b"\0")
    with pytest.raises(ValueError, match=r"differs in \['policies'\]"):
        collect(config(out, ppo_zip, policy_episodes=1, policies=[f"point-reach={changed}"]), progress=False)


def test_datasets_without_policies_keep_their_records(tmp_path, ppo_zip):
    cfg = config(tmp_path / "ds", ppo_zip, policies=[], policy_episodes=0)
    assert not {"policies", "policy_episodes", "policy_fraction"} & set(cfg.meta())


def test_bad_policy_arguments_name_the_fix(tmp_path, ppo_zip):
    with pytest.raises(ValueError, match="write TASK=REF"):
        PolicySource.parse(str(ppo_zip))
    with pytest.raises(FileNotFoundError, match="no saved model"):
        PolicySource.parse("point-reach=missing.zip")
    with pytest.raises(ValueError, match="not collected"):
        parse_policies([f"window-close-v3={ppo_zip}"], ["point-reach"], 1)
    with pytest.raises(ValueError, match="no --policies"):
        parse_policies([], ["point-reach"], 2)
    with pytest.raises(ValueError, match="--policy-episodes 0"):
        parse_policies([f"point-reach={ppo_zip}"], ["point-reach"], 0)
    with pytest.raises(ImportError, match="cannot import"):
        PolicySource.parse("point-reach=no_such_module:policy")


def test_tasks_without_policies_collect_none(tmp_path, ppo_zip):
    spec, other = TaskSpec.from_dict(POINT), TaskSpec.from_dict({**POINT, "name": "point-other"})
    cfg = config(tmp_path / "ds", ppo_zip, tasks=[spec.name, other.name], specs={spec.name: spec, other.name: other})
    assert (cfg.episodes(spec.name), cfg.episodes(other.name)) == (5, 2)
    assert (cfg.num_chunks(spec.name), cfg.num_chunks(other.name), cfg.num_chunks()) == (3, 1, 3)
    assert list(cfg.meta()["policies"]) == [spec.name] and list(cfg.meta()["policy_fraction"]) == [spec.name]
